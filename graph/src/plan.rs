//! A small graph IR for the denoisers: a builder collects values (activation tensors, by shape)
//! and nodes (recording closures), in program order. A node declares what it reads and writes
//! through a [`NodeBuilder`] (kajiya's pass builder is the model): each declaration returns a
//! [`Slot`], and the recording closure sees only the [`NodeIo`] of its own slots, so a value
//! it did not declare cannot be reached; a slot of another node fails the build with the
//! node's label. `finish` computes each value's live range from the declarations, packs all
//! planned values into ONE device arena (greedy: largest first, lowest offset that does not
//! overlap a value alive at the same time), allocates it once, and records every node into one
//! command graph. Aliased regions are separated by the barriers the recorder derives from
//! overlapping ranges, so reuse needs no extra care.

use lasvk_engine::{BufferView, CommandGraph, Context, DType, Location, Recorder, Tensor};

use crate::error::{Error, Result};

/// A value of the graph: a handle for declaring node I/O, never a way to reach the tensor.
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

type RecordFn = Box<dyn FnOnce(&mut Recorder, &NodeIo) -> lasvk_engine::Result<()>>;

struct Node {
    label: String,
    /// Declared values, in slot order.
    io: Vec<usize>,
    record: Option<RecordFn>,
}

/// One declared read or write of a node: the only key to its tensor inside the node's
/// recording closure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot {
    node: usize,
    index: usize,
}

/// The tensors a node declared, handed to its recording closure.
///
/// Only slots reach tensors; a planner value does not:
/// ```compile_fail
/// # fn f(p: &mut lasvk_graph::plan::Planner, v: lasvk_graph::plan::V) {
/// let n = p.node("reads what it did not declare");
/// n.record(move |_, io| io.get(v).map(|_| ()));
/// # }
/// ```
pub struct NodeIo<'a> {
    node: usize,
    label: &'a str,
    tensors: Vec<&'a Tensor>,
    /// Set when a foreign slot was asked for: the build fails with this node's label.
    undeclared: std::cell::Cell<bool>,
}

impl<'a> NodeIo<'a> {
    /// The tensor of a slot this node declared.
    pub fn get(&self, slot: Slot) -> lasvk_engine::Result<&'a Tensor> {
        if slot.node != self.node {
            self.undeclared.set(true);
            return Err(lasvk_engine::Error::Invalid(format!("graph node `{}`: undeclared tensor", self.label)));
        }
        Ok(self.tensors[slot.index])
    }

    /// `get` of an optional slot.
    pub fn opt(&self, slot: Option<Slot>) -> lasvk_engine::Result<Option<&'a Tensor>> {
        slot.map(|s| self.get(s)).transpose()
    }
}

/// Declares one node's reads and writes, then takes its recording closure.
pub struct NodeBuilder<'p> {
    planner: &'p mut Planner,
    node: usize,
}

impl NodeBuilder<'_> {
    fn declare(&mut self, v: V) -> Slot {
        let i = self.node;
        let val = &mut self.planner.values[v.0];
        val.first = val.first.min(i);
        val.last = val.last.max(i);
        let io = &mut self.planner.nodes[i].io;
        io.push(v.0);
        Slot { node: i, index: io.len() - 1 }
    }

    /// A value the node reads.
    pub fn read(&mut self, v: V) -> Slot {
        self.declare(v)
    }

    /// A value the node writes.
    pub fn write(&mut self, v: V) -> Slot {
        self.declare(v)
    }

    /// `read` of an optional value.
    pub fn read_opt(&mut self, v: Option<V>) -> Option<Slot> {
        v.map(|v| self.declare(v))
    }

    /// The shape of a value.
    pub fn shape(&self, v: V) -> &[usize] {
        self.planner.shape(v)
    }

    /// The node's recording: it sees only the tensors declared above.
    pub fn record(self, record: impl FnOnce(&mut Recorder, &NodeIo) -> lasvk_engine::Result<()> + 'static) {
        self.planner.nodes[self.node].record = Some(Box::new(record));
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

    /// A new node, labelled for errors: declare its reads and writes on the builder, then
    /// give it its recording closure.
    pub fn node(&mut self, label: impl Into<String>) -> NodeBuilder<'_> {
        self.nodes.push(Node { label: label.into(), io: Vec::new(), record: None });
        let node = self.nodes.len() - 1;
        NodeBuilder { planner: self, node }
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
        let mut rec = self.ctx.recorder(&self.label);
        for (i, node) in self.nodes.into_iter().enumerate() {
            let record =
                node.record.ok_or_else(|| Error::invalid(format!("graph node `{}` was never recorded", node.label)))?;
            let io = NodeIo {
                node: i,
                label: &node.label,
                tensors: node.io.iter().map(|&v| &tensors[v]).collect(),
                undeclared: std::cell::Cell::new(false),
            };
            let recorded = record(&mut rec, &io);
            if io.undeclared.get() {
                return Err(Error::UndeclaredAccess { node: node.label });
            }
            recorded?;
        }
        Ok(Planned { graph: rec.finish()?, arena_bytes: arena, unplanned_bytes: unplanned })
    }
}
