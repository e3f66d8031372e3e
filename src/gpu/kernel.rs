//! Generic compute kernels over two storage buffers (binding 0 in, binding 1 out),
//! for shader-level test benches and small compute utilities. A run is one
//! submission through the same `Commands` (and lock) as `Gpu::dispatch`.

use std::sync::Arc;

use ash::vk;
use vk::{AccessFlags as A, BufferUsageFlags as U, PipelineStageFlags as S};

use super::context::Context;
use super::dispatch::read_timestamps;
use super::pipeline::{check as check_shader, descriptor_write, Handles};
use super::resources::{barrier, Buffer, DEVICE, READBACK, UPLOAD};
use super::Gpu;
use crate::{Error, Result};

/// The kernel interface, set 0, compute stage: 0 input (readonly), 1 output; std430.
pub(crate) const BINDINGS: [vk::DescriptorType; 2] = [vk::DescriptorType::STORAGE_BUFFER; 2];

/// A compute pipeline over two storage buffers: binding 0 = input (readonly in
/// GLSL), binding 1 = output, both std430, descriptor set 0; plus an optional
/// push-constant block (stage COMPUTE, offset 0) of up to `maxPushConstantsSize`
/// bytes (at least 128 on every device). Made by `Gpu::kernel`, run by `Gpu::run_kernel`.
pub struct Kernel {
    handles: Handles,
    workgroup: u32,
    push_bytes: u32,
}

impl Kernel {
    /// The workgroup size (local_size_x) it was specialised with.
    pub fn workgroup(&self) -> u32 {
        self.workgroup
    }

    /// The push-constant block's size in bytes (0: none); `run_kernel` wants exactly this many.
    pub fn push_constant_bytes(&self) -> u32 {
        self.push_bytes
    }
}

/// What `Gpu::run_kernel` read back.
#[derive(Debug, Clone, PartialEq)]
pub struct KernelOutput {
    /// Binding 1, `output_len` bytes; zero wherever the shader wrote nothing.
    pub bytes: Vec<u8>,
    /// The dispatch's time from GPU timestamps; None if the queue has none.
    pub gpu_ms: Option<f64>,
}

impl Gpu {
    /// Creates a kernel (see `Kernel`). `spec`: (constant_id, u32) pairs; the shader
    /// declares `layout(local_size_x_id = 0) in;` (1-D) and id 0 is filled from
    /// `workgroup` when missing (if given, it must equal `workgroup`). Ids other
    /// than 0 are the shader's own. `push_constant_bytes` (a multiple of 4, 0 for
    /// none) is the size of the shader's push-constant block.
    pub fn kernel(
        &self,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: u32,
        push_constant_bytes: u32,
    ) -> Result<Kernel> {
        let ctx = &self.ctx;
        let spec = check_shader(ctx, spirv, spec, &[workgroup])?;
        let max = ctx.limits.max_push_constants_size;
        if push_constant_bytes % 4 != 0 {
            return Err(Error::input(format!(
                "push constants of {push_constant_bytes} bytes: not a multiple of 4"
            )));
        }
        if push_constant_bytes > max {
            return Err(Error::Unsupported(format!(
                "push constants of {push_constant_bytes} bytes exceed maxPushConstantsSize {max}"
            )));
        }
        let handles = Handles::build(ctx, spirv, &spec, &BINDINGS, push_constant_bytes)?;
        Ok(Kernel {
            handles,
            workgroup,
            push_bytes: push_constant_bytes,
        })
    }

    /// Uploads `input` (non-empty) to binding 0, zero-fills binding 1 (`output_len`
    /// bytes, non-zero), dispatches enough workgroups for `invocations` (at least 1),
    /// and reads binding 1 back. Lengths are multiples of 4; `push_constants` is
    /// exactly `kernel.push_constant_bytes()` long. Everything is checked against the
    /// device limits before anything is allocated; the four buffers (staging, input,
    /// output, readback) live for this call only.
    ///
    /// The grid: ceil(invocations / workgroup) groups in one row while that fits
    /// `maxComputeWorkGroupCount[0]`, else in as few rows (y) as needed (more than
    /// `maxComputeWorkGroupCount[1]` rows: `Error::Unsupported`). So the shader's
    /// flat index is `gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x
    /// + gl_GlobalInvocationID.x` (just `.x` for small runs), and since the grid is
    /// rounded up, the shader must skip indices past its own count (from a push
    /// constant or `.length()` of a buffer).
    pub fn run_kernel(
        &self,
        kernel: &Kernel,
        input: &[u8],
        output_len: usize,
        push_constants: &[u8],
        invocations: u32,
    ) -> Result<KernelOutput> {
        if !Arc::ptr_eq(&kernel.handles.ctx, &self.ctx) {
            return Err(Error::input("the kernel must come from this Gpu"));
        }
        let ctx = &self.ctx;
        let [gx, gy] = check(
            ctx,
            kernel,
            (input.len(), output_len),
            push_constants,
            invocations,
        )?;
        let (in_len, out_len) = (input.len() as u64, output_len as u64);
        let storage = U::STORAGE_BUFFER | U::TRANSFER_DST;
        let staging = Buffer::new(
            ctx,
            in_len,
            U::TRANSFER_SRC,
            UPLOAD,
            "kernel staging buffer",
        )?;
        staging.write(input)?;
        let src = Buffer::new(ctx, in_len, storage, DEVICE, "kernel input buffer")?;
        let dst = Buffer::new(
            ctx,
            out_len,
            storage | U::TRANSFER_SRC,
            DEVICE,
            "kernel output",
        )?;
        let readback = Buffer::new(ctx, out_len, U::TRANSFER_DST, READBACK, "kernel readback")?;

        let mut state = self.state();
        let commands = &mut state.0;
        let set = commands.fresh_set(kernel.handles.set_layout)?;
        let (src_info, dst_info) = (src.descriptor(), dst.descriptor());
        let write = |binding| descriptor_write(set, &BINDINGS, binding);
        let writes = [
            write(0).buffer_info(&src_info),
            write(1).buffer_info(&dst_info),
        ];
        unsafe { ctx.device.update_descriptor_sets(&writes, &[]) };

        let timestamps = commands.timestamps;
        let timed = timestamps != vk::QueryPool::null();
        commands.submit(|d, cb| unsafe {
            if timed {
                d.cmd_reset_query_pool(cb, timestamps, 0, 2);
            }
            barrier(
                d,
                cb,
                (S::HOST, S::TRANSFER),
                (A::HOST_WRITE, A::TRANSFER_READ),
                &[],
            );
            let copy = |size| [vk::BufferCopy::default().size(size)];
            d.cmd_copy_buffer(cb, staging.buffer, src.buffer, &copy(in_len));
            d.cmd_fill_buffer(cb, dst.buffer, 0, vk::WHOLE_SIZE, 0);
            let shader = A::SHADER_READ | A::SHADER_WRITE;
            barrier(
                d,
                cb,
                (S::TRANSFER, S::COMPUTE_SHADER),
                (A::TRANSFER_WRITE, shader),
                &[],
            );

            let bind = vk::PipelineBindPoint::COMPUTE;
            d.cmd_bind_pipeline(cb, bind, kernel.handles.pipeline);
            d.cmd_bind_descriptor_sets(cb, bind, kernel.handles.layout, 0, &[set], &[]);
            if !push_constants.is_empty() {
                let stage = vk::ShaderStageFlags::COMPUTE;
                d.cmd_push_constants(cb, kernel.handles.layout, stage, 0, push_constants);
            }
            if timed {
                d.cmd_write_timestamp(cb, S::COMPUTE_SHADER, timestamps, 0);
            }
            d.cmd_dispatch(cb, gx, gy, 1);
            if timed {
                d.cmd_write_timestamp(cb, S::COMPUTE_SHADER, timestamps, 1);
            }

            let read = (A::SHADER_WRITE, A::TRANSFER_READ);
            barrier(d, cb, (S::COMPUTE_SHADER, S::TRANSFER), read, &[]);
            d.cmd_copy_buffer(cb, dst.buffer, readback.buffer, &copy(out_len));
            barrier(
                d,
                cb,
                (S::TRANSFER, S::HOST),
                (A::TRANSFER_WRITE, A::HOST_READ),
                &[],
            );
        })?;
        Ok(KernelOutput {
            bytes: readback.read(0, output_len)?,
            gpu_ms: read_timestamps(ctx, timestamps)?,
        })
    }
}

/// Checks a run against the kernel and the device limits; returns the grid.
fn check(
    ctx: &Context,
    kernel: &Kernel,
    (input, output): (usize, usize),
    push: &[u8],
    invocations: u32,
) -> Result<[u32; 2]> {
    if input == 0 || output == 0 || input % 4 != 0 || output % 4 != 0 {
        return Err(Error::input(format!(
            "kernel input and output must be non-empty multiples of 4 bytes, \
             got {input} and {output}"
        )));
    }
    if push.len() != kernel.push_bytes as usize {
        return Err(Error::input(format!(
            "{} push-constant bytes for a kernel made with {}",
            push.len(),
            kernel.push_bytes
        )));
    }
    if invocations == 0 {
        return Err(Error::input("a kernel run needs at least 1 invocation"));
    }
    let range = ctx.limits.max_storage_buffer_range as u64;
    for (what, len) in [("input", input as u64), ("output", output as u64)] {
        if len > range {
            return Err(Error::Unsupported(format!(
                "kernel {what} of {len} bytes exceeds maxStorageBufferRange {range}"
            )));
        }
        if len > ctx.max_allocation {
            return Err(Error::OutOfMemory(format!(
                "kernel {what} of {len} bytes exceeds maxMemoryAllocationSize {}",
                ctx.max_allocation
            )));
        }
    }
    // Both buffers have a device-local copy and a host-visible one.
    let total = input as u64 + output as u64;
    type F = vk::MemoryPropertyFlags;
    for (flags, what) in [
        (F::DEVICE_LOCAL, "device-local"),
        (F::HOST_VISIBLE, "host-visible"),
    ] {
        let m = &ctx.memory;
        let heap = m.memory_types[..m.memory_type_count as usize]
            .iter()
            .filter(|t| t.property_flags.contains(flags))
            .map(|t| m.memory_heaps[t.heap_index as usize].size)
            .max()
            .unwrap_or(0);
        if total > heap {
            return Err(Error::OutOfMemory(format!(
                "kernel buffers need {total} bytes of {what} memory, the largest such heap has {heap}"
            )));
        }
    }
    grid(
        invocations,
        kernel.workgroup,
        ctx.limits.max_compute_work_group_count,
    )
}

/// Workgroups [x, y] for `invocations`: one row while maxComputeWorkGroupCount[0]
/// allows, else as few rows as needed; the flat index must fit in 32 bits.
pub(crate) fn grid(invocations: u32, workgroup: u32, max: [u32; 3]) -> Result<[u32; 2]> {
    let groups = invocations.div_ceil(workgroup);
    let rows = groups.div_ceil(max[0]);
    let cols = groups.div_ceil(rows);
    let flat = cols as u64 * rows as u64 * workgroup as u64;
    if rows > max[1] || flat > 1 << 32 {
        return Err(Error::Unsupported(format!(
            "{invocations} invocations in workgroups of {workgroup} need {cols}x{rows} groups: \
             over maxComputeWorkGroupCount {max:?} or a 32-bit flat index"
        )));
    }
    Ok([cols, rows])
}
