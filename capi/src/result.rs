//! Generation results: meshes as host arrays, or as Vulkan buffers on an attached device.

use std::sync::Arc;

use ash::vk;
use lasvk_engine::{Context, Error, Tensor};

use lasvk_graph::pipeline::Shape;

use crate::context::ContextState;
use crate::generate::check_validation;
use crate::handles::{self, Object};
use crate::status::{check_struct, fail, guard, out_ptr, Failure, LasvkStatus, Outcome};
use crate::vk_types::{VkBuffer, VkFence};

/// Opaque generation result.
#[allow(non_camel_case_types)]
pub struct LasvkResult_T {
    _private: [u8; 0],
}
pub type LasvkResult = *mut LasvkResult_T;

/// Host arrays in every result (`lasvk_result_mesh`).
pub const LASVK_OUTPUT_HOST: u32 = 1;

/// Vulkan vertex and index buffers on the host's device (`lasvk_result_buffers`; attached
/// contexts only).
pub const LASVK_OUTPUT_VULKAN_BUFFERS: u32 = 2;

/// One generated mesh as host arrays, owned by the result.
#[repr(C)]
pub struct LasvkMesh {
    /// sizeof(LasvkMesh), set by the caller.
    pub struct_size: u32,
    pub vertex_count: u32,
    /// 3 per triangle.
    pub index_count: u32,
    /// Occupied 64^3 cells and SDF leaves the shape was made from.
    pub cells: u32,
    pub leaves: u32,
    pub reserved: u32,
    /// vertex_count x 3 floats (x, y, z), inside the unit sphere, y up.
    pub positions: *const f32,
    /// vertex_count x 3 floats, unit length.
    pub normals: *const f32,
    /// index_count indices, counter-clockwise triangles.
    pub indices: *const u32,
}

/// One generated mesh as Vulkan buffers on the host's device, owned by the result.
#[repr(C)]
pub struct LasvkMeshBuffers {
    /// sizeof(LasvkMeshBuffers), set by the caller.
    pub struct_size: u32,
    pub vertex_count: u32,
    pub index_count: u32,
    pub reserved: u32,
    /// Tightly packed float3 positions and normals, and uint32 indices, from offset 0;
    /// usable as vertex, index, storage and transfer-source buffers.
    pub positions: VkBuffer,
    pub normals: VkBuffer,
    pub indices: VkBuffer,
    /// Signalled once the buffers hold the mesh: wait on it before the first use (do not
    /// reset or destroy it).
    pub ready: VkFence,
}

struct HostMesh {
    positions: Vec<f32>,
    normals: Vec<f32>,
    indices: Vec<u32>,
    cells: u32,
    leaves: u32,
}

/// The meshes' device copies and the fence that says when they are ready.
struct DeviceMeshes {
    ctx: Context,
    meshes: Vec<[Tensor; 3]>,
    ready: vk::Fence,
}

impl Drop for DeviceMeshes {
    fn drop(&mut self) {
        // SAFETY: the fence was created signalled on this device and never submitted, so
        // the GPU does not use it; the buffers are freed by their own drop.
        unsafe { self.ctx.raw_device().destroy_fence(self.ready, None) };
    }
}

pub(crate) struct ResultState {
    /// Keeps the context alive (and `lasvk_context_destroy` refusing) while the result lives.
    _context: Arc<ContextState>,
    meshes: Vec<HostMesh>,
    device: Option<DeviceMeshes>,
}

/// The meshes of `shapes` (and their device copies with `want_buffers`) as a new result
/// handle written to `out`.
pub(crate) fn publish_result(
    state: &Arc<ContextState>,
    shapes: Vec<Shape>,
    want_buffers: bool,
    out: *mut LasvkResult,
) -> Outcome {
    let meshes: Vec<HostMesh> = shapes
        .into_iter()
        .map(|s| HostMesh {
            positions: s.mesh.positions.iter().flatten().copied().collect(),
            normals: s.mesh.normals.iter().flatten().copied().collect(),
            indices: s.mesh.indices.iter().flatten().copied().collect(),
            cells: s.cells as u32,
            leaves: s.leaves as u32,
        })
        .collect();
    let device = if want_buffers { Some(upload(&state.ctx, &meshes)?) } else { None };
    check_validation(&state.ctx)?;
    let result = ResultState { _context: state.clone(), meshes, device };
    let id = handles::insert(Object::Result(Arc::new(result)));
    // SAFETY: checked non-null by the caller.
    unsafe { *out = id as LasvkResult };
    Ok(())
}

fn result_of(handle: LasvkResult) -> Outcome<Arc<ResultState>> {
    match handles::get(handle as u64, "result")? {
        Object::Result(r) => Ok(r),
        _ => unreachable!("kind checked"),
    }
}

/// Device copies of the meshes, and a fence that is signalled once they are complete (the
/// uploads finish before this returns, so it is created signalled).
fn upload(ctx: &Context, meshes: &[HostMesh]) -> Outcome<DeviceMeshes> {
    let mut out = Vec::new();
    for (i, m) in meshes.iter().enumerate() {
        let n = m.positions.len() / 3;
        // Empty meshes still get (minimum-size) buffers, so every handle is valid.
        let positions = ctx.upload(&m.positions, &[n, 3], &format!("mesh {i} positions"))?;
        let normals = ctx.upload(&m.normals, &[n, 3], &format!("mesh {i} normals"))?;
        let indices = ctx.upload_u32(&m.indices, &[m.indices.len()], &format!("mesh {i} indices"))?;
        out.push([positions, normals, indices]);
    }
    let info = vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED);
    // SAFETY: plain creation on the context's live device; destroyed in DeviceMeshes::drop.
    let ready = unsafe { ctx.raw_device().create_fence(&info, None) }
        .map_err(|result| Failure::from(Error::Vulkan { call: "vkCreateFence", result }))?;
    Ok(DeviceMeshes { ctx: ctx.clone(), meshes: out, ready })
}

/// The number of meshes in `result`.
///
/// # Safety
/// `count` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_count(result: LasvkResult, count: *mut u32) -> LasvkStatus {
    guard("lasvk_result_count", || {
        let r = result_of(result)?;
        let count = out_ptr(count, "count")?;
        // SAFETY: checked non-null.
        unsafe { *count = r.meshes.len() as u32 };
        Ok(())
    })
}

fn mesh_index(r: &ResultState, index: u32) -> Outcome<usize> {
    if index as usize >= r.meshes.len() {
        return fail(
            LasvkStatus::LasvkErrorInvalidArgument,
            format!("mesh {index} of a result with {}", r.meshes.len()),
        );
    }
    Ok(index as usize)
}

/// Mesh `index` of `result` as host arrays (valid until the result is destroyed).
///
/// # Safety
/// `mesh` must be null or point at a LasvkMesh.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_mesh(result: LasvkResult, index: u32, mesh: *mut LasvkMesh) -> LasvkStatus {
    guard("lasvk_result_mesh", || {
        let r = result_of(result)?;
        // SAFETY: valid struct or null (checked).
        unsafe { check_struct(mesh.cast_const(), "LasvkMesh") }?;
        let m = &r.meshes[mesh_index(&r, index)?];
        let out = LasvkMesh {
            struct_size: size_of::<LasvkMesh>() as u32,
            vertex_count: (m.positions.len() / 3) as u32,
            index_count: m.indices.len() as u32,
            cells: m.cells,
            leaves: m.leaves,
            reserved: 0,
            positions: m.positions.as_ptr(),
            normals: m.normals.as_ptr(),
            indices: m.indices.as_ptr(),
        };
        // SAFETY: checked; the arrays live in the result, which the table keeps alive.
        unsafe { mesh.write(out) };
        Ok(())
    })
}

/// Mesh `index` of `result` as Vulkan buffers (results generated with
/// LASVK_OUTPUT_VULKAN_BUFFERS); valid until the result is destroyed.
///
/// # Safety
/// `buffers` must be null or point at a LasvkMeshBuffers.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_buffers(
    result: LasvkResult,
    index: u32,
    buffers: *mut LasvkMeshBuffers,
) -> LasvkStatus {
    guard("lasvk_result_buffers", || {
        let r = result_of(result)?;
        // SAFETY: valid struct or null (checked).
        unsafe { check_struct(buffers.cast_const(), "LasvkMeshBuffers") }?;
        let i = mesh_index(&r, index)?;
        let Some(device) = &r.device else {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                "this result was generated without LASVK_OUTPUT_VULKAN_BUFFERS",
            );
        };
        let [p, n, ix] = &device.meshes[i];
        let out = LasvkMeshBuffers {
            struct_size: size_of::<LasvkMeshBuffers>() as u32,
            vertex_count: (r.meshes[i].positions.len() / 3) as u32,
            index_count: r.meshes[i].indices.len() as u32,
            reserved: 0,
            positions: p.view.buffer.raw_handle(),
            normals: n.view.buffer.raw_handle(),
            indices: ix.view.buffer.raw_handle(),
            ready: device.ready,
        };
        // SAFETY: checked non-null with the right size.
        unsafe { buffers.write(out) };
        Ok(())
    })
}

/// Destroys a result: its host arrays, and its buffers and fence. The host must have
/// finished every GPU use of the buffers first (las-vk does not wait for the host's work).
///
/// # Safety
/// Any value may be passed as the handle.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_destroy(result: LasvkResult) -> LasvkStatus {
    guard("lasvk_result_destroy", || {
        handles::remove(result as u64, "result", |_| Ok(()))?;
        Ok(())
    })
}
