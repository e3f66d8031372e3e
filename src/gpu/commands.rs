//! Command submission: one reusable command buffer, fence, descriptor pool and
//! timestamp pool, for one submission at a time (the host waits for each);
//! the pipeline-barrier helper and the timestamps.

use std::sync::Arc;

use ash::vk;

use super::context::Context;
use super::pipeline::{KERNEL_BINDINGS, RAYCAST_BINDINGS};
use crate::error::VkContext;
use crate::{Error, Result};

/// What a submission needs, reused (one submission at a time, host waits for each).
pub(crate) struct Commands {
    ctx: Arc<Context>,
    pool: vk::CommandPool,
    cb: vk::CommandBuffer,
    fence: vk::Fence,
    descriptors: vk::DescriptorPool,
    /// Two timestamps around the dispatch; null when the queue has no timestamps.
    timestamps: vk::QueryPool,
}

impl Commands {
    pub fn new(ctx: &Arc<Context>) -> Result<Commands> {
        let d = &ctx.device;
        let mut c = Commands {
            ctx: ctx.clone(),
            pool: vk::CommandPool::null(),
            cb: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            descriptors: vk::DescriptorPool::null(),
            timestamps: vk::QueryPool::null(),
        };
        let info = vk::CommandPoolCreateInfo::default().queue_family_index(ctx.queue_family);
        c.pool = unsafe { d.create_command_pool(&info, None) }.vk_context("vkCreateCommandPool")?;
        let info = vk::CommandBufferAllocateInfo::default()
            .command_pool(c.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        c.cb =
            unsafe { d.allocate_command_buffers(&info) }.vk_context("vkAllocateCommandBuffers")?[0];
        c.fence = unsafe { d.create_fence(&vk::FenceCreateInfo::default(), None) }
            .vk_context("vkCreateFence")?;
        // One set at a time, of either interface: the ray caster's or a kernel's.
        let sizes: Vec<_> = RAYCAST_BINDINGS
            .iter()
            .chain(&KERNEL_BINDINGS)
            .map(|binding| vk::DescriptorPoolSize {
                ty: binding.descriptor_type(),
                descriptor_count: 1,
            })
            .collect();
        let info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes);
        c.descriptors = unsafe { d.create_descriptor_pool(&info, None) }
            .vk_context("vkCreateDescriptorPool")?;
        if ctx.timestamp_bits > 0 {
            let info = vk::QueryPoolCreateInfo::default()
                .query_type(vk::QueryType::TIMESTAMP)
                .query_count(2);
            c.timestamps =
                unsafe { d.create_query_pool(&info, None) }.vk_context("vkCreateQueryPool")?;
        }
        Ok(c)
    }

    /// The device owner.
    pub fn ctx(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The timestamp queries, for recording.
    pub fn timestamps(&self) -> Timestamps {
        Timestamps {
            pool: self.timestamps,
        }
    }

    /// Milliseconds between the two timestamps of the last submission, or
    /// None without timestamp support.
    pub fn elapsed_ms(&self) -> Result<Option<f64>> {
        if self.timestamps == vk::QueryPool::null() {
            return Ok(None);
        }
        let ctx = &self.ctx;
        let mut ticks = [0u64; 2];
        let flags = vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT;
        unsafe {
            ctx.device
                .get_query_pool_results(self.timestamps, 0, &mut ticks, flags)
        }
        .vk_context("vkGetQueryPoolResults")?;
        let mask = match ctx.timestamp_bits {
            64.. => u64::MAX,
            bits => (1u64 << bits) - 1,
        };
        let delta = ticks[1].wrapping_sub(ticks[0]) & mask;
        Ok(Some(
            delta as f64 * ctx.limits.timestamp_period as f64 / 1e6,
        ))
    }

    /// A fresh descriptor set of `layout`; frees the previous one (whose submission
    /// has finished: the host waits for each).
    pub(crate) fn fresh_set(&self, layout: vk::DescriptorSetLayout) -> Result<vk::DescriptorSet> {
        let d = &self.ctx.device;
        let pool = self.descriptors;
        unsafe { d.reset_descriptor_pool(pool, vk::DescriptorPoolResetFlags::empty()) }
            .vk_context("vkResetDescriptorPool")?;
        let layouts = [layout];
        let info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        Ok(unsafe { d.allocate_descriptor_sets(&info) }.vk_context("vkAllocateDescriptorSets")?[0])
    }

    /// Records with `record`, submits, and waits until the device is done.
    pub fn submit(&mut self, record: impl FnOnce(&ash::Device, vk::CommandBuffer)) -> Result<()> {
        let d = &self.ctx.device;
        let cb = self.cb;
        unsafe { d.reset_fences(&[self.fence]) }.vk_context("vkResetFences")?;
        // One buffer per pool: resetting the pool is the cheap way to reset it.
        unsafe { d.reset_command_pool(self.pool, vk::CommandPoolResetFlags::empty()) }
            .vk_context("vkResetCommandPool")?;
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        unsafe { d.begin_command_buffer(cb, &begin) }.vk_context("vkBeginCommandBuffer")?;
        record(d, cb);
        unsafe { d.end_command_buffer(cb) }.vk_context("vkEndCommandBuffer")?;
        let cbs = [cb];
        let submit = [vk::SubmitInfo::default().command_buffers(&cbs)];
        unsafe { d.queue_submit(self.ctx.queue, &submit, self.fence) }
            .vk_context("vkQueueSubmit")?;
        let timeout = self.ctx.fence_timeout;
        let nanos = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
        match unsafe { d.wait_for_fences(&[self.fence], true, nanos) } {
            Ok(()) => Ok(()),
            Err(vk::Result::TIMEOUT) => {
                // The device may still run the work: nothing it uses may be freed.
                self.ctx.abandon();
                Err(Error::Timeout(format!(
                    "the GPU {} did not finish a submission within {timeout:?}: it hangs, or the \
                     limit is too short (--fence-timeout, VOXCAST_FENCE_TIMEOUT)",
                    self.ctx.info.name
                )))
            }
            Err(e) => {
                // Resources are freed when we return: make sure nothing still uses them.
                let _ = unsafe { d.device_wait_idle() };
                Err(e).vk_context(&format!("waiting for the GPU {}", self.ctx.info.name))
            }
        }
    }
}

impl Drop for Commands {
    fn drop(&mut self) {
        if !self.ctx.may_destroy() {
            return; // the device may still use it (Context::abandon)
        }
        unsafe {
            let d = &self.ctx.device;
            let _ = d.device_wait_idle();
            d.destroy_query_pool(self.timestamps, None);
            d.destroy_descriptor_pool(self.descriptors, None);
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.pool, None); // frees the command buffer
        }
    }
}

/// Records one pipeline barrier: a global memory barrier for `access` (buffers need
/// nothing finer) plus `images` for layout transitions.
pub(crate) fn barrier(
    d: &ash::Device,
    cb: vk::CommandBuffer,
    (src, dst): (vk::PipelineStageFlags, vk::PipelineStageFlags),
    (src_access, dst_access): (vk::AccessFlags, vk::AccessFlags),
    images: &[vk::ImageMemoryBarrier],
) {
    let memory = [vk::MemoryBarrier::default()
        .src_access_mask(src_access)
        .dst_access_mask(dst_access)];
    let flags = vk::DependencyFlags::empty();
    unsafe { d.cmd_pipeline_barrier(cb, src, dst, flags, &memory, &[], images) };
}

/// The two timestamp queries around a submission's work, recorded where the
/// queue has timestamps (and nothing where it has none).
#[derive(Clone, Copy)]
pub(crate) struct Timestamps {
    /// Null without timestamps.
    pool: vk::QueryPool,
}

impl Timestamps {
    /// Resets both queries; before either is written in a submission.
    pub fn reset(self, d: &ash::Device, cb: vk::CommandBuffer) {
        if self.pool != vk::QueryPool::null() {
            unsafe { d.cmd_reset_query_pool(cb, self.pool, 0, 2) };
        }
    }

    /// The first timestamp, once the commands before it have passed `stage`.
    pub fn start(self, d: &ash::Device, cb: vk::CommandBuffer, stage: vk::PipelineStageFlags) {
        self.write(d, cb, stage, 0);
    }

    /// The second timestamp, once the commands before it have passed `stage`.
    pub fn end(self, d: &ash::Device, cb: vk::CommandBuffer, stage: vk::PipelineStageFlags) {
        self.write(d, cb, stage, 1);
    }

    fn write(
        self,
        d: &ash::Device,
        cb: vk::CommandBuffer,
        stage: vk::PipelineStageFlags,
        query: u32,
    ) {
        if self.pool != vk::QueryPool::null() {
            unsafe { d.cmd_write_timestamp(cb, stage, self.pool, query) };
        }
    }
}
