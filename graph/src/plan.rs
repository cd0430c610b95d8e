//! A small graph IR for the denoisers: a builder collects values (activation tensors, by shape)
//! and nodes (recording closures that declare which values they use), in program order. `finish`
//! computes each value's live range, packs all planned values into ONE device arena (greedy:
//! largest first, lowest offset that does not overlap a value alive at the same time), allocates
//! it once, and records every node into one command graph. Aliased regions are separated by the
//! barriers the recorder derives from overlapping ranges, so reuse needs no extra care.

use lasvk_engine::{BufferView, CommandGraph, Context, DType, Location, Recorder, Result, Tensor};

/// A value of the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct V(usize);

enum Backing {
    Planned { bytes: u64 },
    External(Tensor),
}

struct Value {
    shape: Vec<usize>,
    dtype: DType,
    backing: Backing,
    first: usize,
    last: usize,
}

type RecordFn = Box<dyn FnOnce(&mut Recorder, &Resolved) -> Result<()>>;

struct Node {
    record: RecordFn,
}

/// The tensors of every value, once planned.
pub struct Resolved {
    tensors: Vec<Tensor>,
}

impl Resolved {
    pub fn get(&self, v: V) -> &Tensor {
        &self.tensors[v.0]
    }
}

/// Collects values and nodes.
pub struct Planner {
    ctx: Context,
    label: String,
    values: Vec<Value>,
    nodes: Vec<Node>,
}

/// A recorded, planned graph.
pub struct Planned {
    pub graph: CommandGraph,
    pub tensors: Resolved,
    /// Bytes of the activation arena.
    pub arena_bytes: u64,
    /// What one buffer per activation would have taken.
    pub unplanned_bytes: u64,
}

impl Planner {
    pub fn new(ctx: &Context, label: &str) -> Self {
        Planner { ctx: ctx.clone(), label: label.to_string(), values: Vec::new(), nodes: Vec::new() }
    }

    /// A planned f32 activation.
    pub fn value(&mut self, shape: &[usize]) -> V {
        let bytes = (shape.iter().product::<usize>() as u64 * 4).max(16);
        self.values.push(Value {
            shape: shape.to_vec(),
            dtype: DType::F32,
            backing: Backing::Planned { bytes },
            first: usize::MAX,
            last: 0,
        });
        V(self.values.len() - 1)
    }

    /// A tensor that lives outside the plan (inputs, outputs, weights, structure maps).
    pub fn external(&mut self, t: &Tensor) -> V {
        self.values.push(Value {
            shape: t.shape.clone(),
            dtype: t.dtype,
            backing: Backing::External(t.clone()),
            first: 0,
            last: usize::MAX,
        });
        V(self.values.len() - 1)
    }

    pub fn shape(&self, v: V) -> &[usize] {
        &self.values[v.0].shape
    }

    /// A node that reads or writes `uses` when recorded.
    pub fn node(&mut self, uses: &[V], record: impl FnOnce(&mut Recorder, &Resolved) -> Result<()> + 'static) {
        let i = self.nodes.len();
        for v in uses {
            let val = &mut self.values[v.0];
            val.first = val.first.min(i);
            val.last = val.last.max(i);
        }
        self.nodes.push(Node { record: Box::new(record) });
    }

    /// Plans the arena, allocates it and records every node.
    pub fn finish(self) -> Result<Planned> {
        let info = self.ctx.info();
        let align = info.min_storage_buffer_offset_alignment.max(info.min_texel_buffer_offset_alignment).max(256);
        // Greedy placement, largest first.
        let mut order: Vec<usize> =
            (0..self.values.len()).filter(|&i| matches!(self.values[i].backing, Backing::Planned { .. })).collect();
        let bytes_of = |i: usize| match self.values[i].backing {
            Backing::Planned { bytes } => bytes.next_multiple_of(align),
            Backing::External(_) => 0,
        };
        order.sort_by_key(|&i| (std::cmp::Reverse(bytes_of(i)), i));
        let mut placed: Vec<(usize, u64, u64)> = Vec::new(); // (value, offset, bytes)
        let mut offsets = vec![0u64; self.values.len()];
        let mut arena = 0u64;
        let mut unplanned = 0u64;
        for &i in &order {
            let (a, b) = (self.values[i].first, self.values[i].last);
            let size = bytes_of(i);
            unplanned += size;
            let mut busy: Vec<(u64, u64)> = placed
                .iter()
                .filter(|&&(j, _, _)| self.values[j].first <= b && a <= self.values[j].last)
                .map(|&(_, o, s)| (o, o + s))
                .collect();
            busy.sort_unstable();
            let mut offset = 0u64;
            for (lo, hi) in busy {
                if offset + size <= lo {
                    break;
                }
                offset = offset.max(hi);
            }
            offsets[i] = offset;
            arena = arena.max(offset + size);
            placed.push((i, offset, size));
        }
        let buffer = self.ctx.buffer(arena.max(16), Location::Device, &format!("{} activations", self.label))?;
        let tensors: Vec<Tensor> = self
            .values
            .iter()
            .enumerate()
            .map(|(i, v)| match &v.backing {
                Backing::External(t) => t.clone(),
                Backing::Planned { bytes } => Tensor {
                    view: BufferView { buffer: buffer.clone(), offset: offsets[i], size: *bytes, f16: false },
                    shape: v.shape.clone(),
                    dtype: v.dtype,
                },
            })
            .collect();
        let resolved = Resolved { tensors };
        let mut rec = self.ctx.recorder(&self.label);
        for node in self.nodes {
            (node.record)(&mut rec, &resolved)?;
        }
        Ok(Planned { graph: rec.finish()?, tensors: resolved, arena_bytes: arena, unplanned_bytes: unplanned })
    }
}
