//! Barriers from declared accesses. Each command states which buffer ranges it reads and
//! writes, and in which pipeline stage; the tracker emits one memory barrier before a command
//! only when it conflicts with an access recorded since the last barrier (read after write,
//! write after read, write after write). Independent commands run without barriers.

use std::ops::Range;

use ash::vk;

/// Pipeline stage of a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stage {
    Compute,
    Transfer,
}

impl Stage {
    fn flags(self) -> vk::PipelineStageFlags {
        match self {
            Stage::Compute => vk::PipelineStageFlags::COMPUTE_SHADER,
            Stage::Transfer => vk::PipelineStageFlags::TRANSFER,
        }
    }
    fn read_access(self) -> vk::AccessFlags {
        match self {
            Stage::Compute => vk::AccessFlags::SHADER_READ | vk::AccessFlags::UNIFORM_READ,
            Stage::Transfer => vk::AccessFlags::TRANSFER_READ,
        }
    }
    fn write_access(self) -> vk::AccessFlags {
        match self {
            Stage::Compute => vk::AccessFlags::SHADER_WRITE,
            Stage::Transfer => vk::AccessFlags::TRANSFER_WRITE,
        }
    }
}

/// One declared access of a command.
#[derive(Clone, Debug)]
pub(crate) struct BufferAccess {
    pub(crate) buffer: vk::Buffer,
    pub(crate) range: Range<u64>,
    pub(crate) write: bool,
}

/// A barrier to record before a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Barrier {
    pub(crate) src_stage: vk::PipelineStageFlags,
    pub(crate) dst_stage: vk::PipelineStageFlags,
    pub(crate) src_access: vk::AccessFlags,
    pub(crate) dst_access: vk::AccessFlags,
}

#[derive(Default)]
pub(crate) struct HazardTracker {
    pending: Vec<(BufferAccess, Stage)>,
}

fn overlaps(a: &Range<u64>, b: &Range<u64>) -> bool {
    a.start < b.end && b.start < a.end
}

impl HazardTracker {
    /// Records a command's accesses; returns the barrier that must precede it, if any.
    pub(crate) fn command(&mut self, accesses: &[BufferAccess], stage: Stage) -> Option<Barrier> {
        let conflict = accesses.iter().any(|a| {
            self.pending
                .iter()
                .any(|(p, _)| p.buffer == a.buffer && (p.write || a.write) && overlaps(&p.range, &a.range))
        });
        let barrier = conflict.then(|| {
            let mut b = Barrier {
                src_stage: vk::PipelineStageFlags::empty(),
                dst_stage: stage.flags(),
                src_access: vk::AccessFlags::empty(),
                dst_access: stage.read_access() | stage.write_access(),
            };
            for (p, s) in &self.pending {
                b.src_stage |= s.flags();
                if p.write {
                    b.src_access |= s.write_access();
                }
            }
            self.pending.clear();
            b
        });
        self.pending.extend(accesses.iter().map(|a| (a.clone(), stage)));
        barrier
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ash::vk::Handle;

    fn acc(buf: u64, r: Range<u64>, write: bool) -> BufferAccess {
        BufferAccess { buffer: vk::Buffer::from_raw(buf), range: r, write }
    }

    #[test]
    fn barriers_only_on_hazards() {
        let mut t = HazardTracker::default();
        // c = a + b; d = a * b: independent, both read a and b.
        assert!(t
            .command(&[acc(1, 0..64, false), acc(2, 0..64, false), acc(3, 0..64, true)], Stage::Compute)
            .is_none());
        assert!(t
            .command(&[acc(1, 0..64, false), acc(2, 0..64, false), acc(4, 0..64, true)], Stage::Compute)
            .is_none());
        // e = c + d: read after write.
        let b = t.command(&[acc(3, 0..64, false), acc(4, 0..64, false), acc(5, 0..64, true)], Stage::Compute).unwrap();
        assert_eq!(b.src_access, vk::AccessFlags::SHADER_WRITE);
        // write after read of c.
        assert!(t.command(&[acc(3, 0..64, true)], Stage::Transfer).is_some());
        // disjoint ranges of the same buffer do not conflict.
        assert!(t.command(&[acc(3, 64..128, true)], Stage::Compute).is_none());
        // overlapping write after write does.
        assert!(t.command(&[acc(3, 100..101, true)], Stage::Compute).is_some());
    }
}
