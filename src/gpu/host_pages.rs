//! Huge pages for the device memory of CPU devices (lavapipe), which is
//! host memory that the driver allocates fresh: each 4 KiB page of a new
//! image or staging buffer is a page fault when an upload first writes it,
//! about half of an upload's time on lavapipe. Advised for transparent huge
//! pages (2 MiB), the same memory takes 512 times fewer faults: the engine
//! CT's upload went from 47-70 to 16-23 ms (docs/speed.md, "Huge pages").
//! The kernel may decline the advice; nothing depends on it but time.

use ash::vk;

/// Allocations from this size on are advised (smaller ones hold few huge pages).
pub const HUGE_PAGES_FROM_BYTES: u64 = 4 << 20;

/// The size of a transparent huge page on x86-64 and most aarch64 kernels.
#[cfg(target_os = "linux")]
const HUGE_PAGE: usize = 2 << 20;

/// Advises the host pages of `memory` (`size` bytes, host-visible, of a CPU
/// device) for transparent huge pages: the whole 2 MiB pages within it.
/// Linux only; elsewhere, and where mapping fails, nothing.
pub fn advise(device: &ash::Device, memory: vk::DeviceMemory, size: u64) {
    #[cfg(target_os = "linux")]
    {
        let flags = vk::MemoryMapFlags::empty();
        let Ok(ptr) = (unsafe { device.map_memory(memory, 0, vk::WHOLE_SIZE, flags) }) else {
            return;
        };
        let (start, end) = (ptr as usize, ptr as usize + size as usize);
        let first = start.next_multiple_of(HUGE_PAGE);
        let last = end / HUGE_PAGE * HUGE_PAGE;
        if last > first {
            // SAFETY: [first, last) lies within the mapping of `memory`;
            // MADV_HUGEPAGE changes how its pages are backed, never their
            // contents, and fails harmlessly on memory it does not apply to.
            unsafe {
                libc::madvise(
                    first as *mut libc::c_void,
                    last - first,
                    libc::MADV_HUGEPAGE,
                )
            };
        }
        unsafe { device.unmap_memory(memory) };
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (device, memory, size);
}
