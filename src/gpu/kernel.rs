//! Generic compute kernels over two storage buffers (binding 0 in, binding 1 out),
//! for shader-level test benches and small compute utilities. A run is one
//! submission through the same `Commands` (and lock) as `Gpu::dispatch`.

use std::sync::Arc;

use ash::vk;
use vk::{AccessFlags as A, BufferUsageFlags as U, PipelineStageFlags as S};

use super::commands::{barrier, Commands};
use super::context::Context;
use super::pipeline::{
    check as check_shader, Handles, KERNEL_BINDINGS, KERNEL_INPUT, KERNEL_OUTPUT,
};
use super::resources::{Buffer, DEVICE, READBACK, UPLOAD};
use crate::{Error, Result};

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

    /// Checks the shader header, workgroup and push-constant size against the
    /// device and builds the pipeline (see `Gpu::kernel`).
    pub(crate) fn new(
        ctx: &Arc<Context>,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: u32,
        push_constant_bytes: u32,
    ) -> Result<Kernel> {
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
        let handles = Handles::build(ctx, spirv, &spec, &KERNEL_BINDINGS, push_constant_bytes)?;
        Ok(Kernel {
            handles,
            workgroup,
            push_bytes: push_constant_bytes,
        })
    }

    pub(crate) fn ctx(&self) -> &Arc<Context> {
        &self.handles.ctx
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

/// One run of a kernel, checked and with its buffers allocated and the input
/// staged, ready to submit (see `Gpu::run_kernel`). The buffers live for this
/// run only.
pub(crate) struct Run<'a> {
    kernel: &'a Kernel,
    push_constants: &'a [u8],
    grid: [u32; 2],
    staging: Buffer,
    src: Buffer,
    dst: Buffer,
    readback: Buffer,
}

impl<'a> Run<'a> {
    /// Checks everything against the kernel and the device limits before
    /// anything is allocated, then allocates the four buffers and stages `input`.
    pub(crate) fn new(
        ctx: &Arc<Context>,
        kernel: &'a Kernel,
        input: &[u8],
        output_len: usize,
        push_constants: &'a [u8],
        invocations: u32,
    ) -> Result<Run<'a>> {
        let grid = check(
            ctx,
            kernel,
            (input.len(), output_len),
            push_constants,
            invocations,
        )?;
        let (in_len, out_len) = (input.len() as u64, output_len as u64);
        let storage = U::STORAGE_BUFFER | U::TRANSFER_DST;
        let mut staging = Buffer::new(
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
        Ok(Run {
            kernel,
            push_constants,
            grid,
            staging,
            src,
            dst,
            readback,
        })
    }

    /// Binds the buffers, uploads, dispatches, and reads binding 1 back.
    pub(crate) fn submit(self, commands: &mut Commands) -> Result<KernelOutput> {
        let Run {
            kernel,
            push_constants,
            grid: [gx, gy],
            staging,
            src,
            dst,
            mut readback,
        } = self;
        let set = commands.fresh_set(kernel.handles.set_layout)?;
        let (src_info, dst_info) = (src.descriptor(), dst.descriptor());
        let writes = [
            KERNEL_INPUT.descriptor_write(set).buffer_info(&src_info),
            KERNEL_OUTPUT.descriptor_write(set).buffer_info(&dst_info),
        ];
        unsafe { commands.ctx().device.update_descriptor_sets(&writes, &[]) };

        let (in_len, out_len) = (src.size, dst.size);
        let timestamps = commands.timestamps();
        let handles = &kernel.handles;
        commands.submit(|d, cb| {
            timestamps.reset(d, cb);
            barrier(
                d,
                cb,
                (S::HOST, S::TRANSFER),
                (A::HOST_WRITE, A::TRANSFER_READ),
                &[],
            );
            let copy = |size| [vk::BufferCopy::default().size(size)];
            unsafe { d.cmd_copy_buffer(cb, staging.buffer, src.buffer, &copy(in_len)) };
            unsafe { d.cmd_fill_buffer(cb, dst.buffer, 0, vk::WHOLE_SIZE, 0) };
            let shader = A::SHADER_READ | A::SHADER_WRITE;
            barrier(
                d,
                cb,
                (S::TRANSFER, S::COMPUTE_SHADER),
                (A::TRANSFER_WRITE, shader),
                &[],
            );

            let bind = vk::PipelineBindPoint::COMPUTE;
            unsafe { d.cmd_bind_pipeline(cb, bind, handles.pipeline) };
            unsafe { d.cmd_bind_descriptor_sets(cb, bind, handles.layout, 0, &[set], &[]) };
            if !push_constants.is_empty() {
                let stage = vk::ShaderStageFlags::COMPUTE;
                unsafe { d.cmd_push_constants(cb, handles.layout, stage, 0, push_constants) };
            }
            timestamps.start(d, cb, S::COMPUTE_SHADER);
            unsafe { d.cmd_dispatch(cb, gx, gy, 1) };
            timestamps.end(d, cb, S::COMPUTE_SHADER);

            let read = (A::SHADER_WRITE, A::TRANSFER_READ);
            barrier(d, cb, (S::COMPUTE_SHADER, S::TRANSFER), read, &[]);
            unsafe { d.cmd_copy_buffer(cb, dst.buffer, readback.buffer, &copy(out_len)) };
            barrier(
                d,
                cb,
                (S::TRANSFER, S::HOST),
                (A::TRANSFER_WRITE, A::HOST_READ),
                &[],
            );
        })?;
        Ok(KernelOutput {
            bytes: readback.read(0, out_len as usize)?,
            gpu_ms: commands.elapsed_ms()?,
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
