//! The few Linux calls of the real-time thread, each wrapped once: the
//! monotonic clock, absolute sleeps, SCHED_FIFO, CPU pinning, mlockall and
//! ppoll. Nothing here allocates. Also, for start-up only, the CPU
//! wake-up latency request ([`LatencyRequest`]) held for the whole run and
//! the other threads kept off the loop's CPU ([`keep_threads_off_cpu`]).

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::os::fd::RawFd;
use std::path::Path;

/// Nanoseconds on CLOCK_MONOTONIC.
pub type Nanos = u64;

/// Reads CLOCK_MONOTONIC.
pub fn now_ns() -> Nanos {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the
    // call; CLOCK_MONOTONIC always exists on Linux, so it cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn timespec(ns: Nanos) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// Sleeps until the absolute monotonic time `deadline_ns`
/// (`clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`), sleeping again
/// after a signal (EINTR). Returns nothing: `clock_nanosleep` reports
/// errors as its return value, not in errno, and the only other ones
/// (EINVAL for a bad timespec or clock) cannot happen with a
/// timespec built here by `timespec` and CLOCK_MONOTONIC; on one the caller simply
/// wakes early.
pub fn sleep_until(deadline_ns: Nanos) {
    let ts = timespec(deadline_ns);
    loop {
        // SAFETY: `ts` is a valid timespec that outlives the call; a null
        // remainder pointer is allowed (and unused) with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Waits until `fd` is readable or the absolute time `deadline_ns` passes,
/// with nanosecond resolution (`ppoll`). Returns whether it is readable.
pub fn wait_readable(fd: RawFd, deadline_ns: Nanos) -> bool {
    let now = now_ns();
    if now >= deadline_ns {
        return false;
    }
    let timeout = timespec(deadline_ns - now);
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: `pfd` is one valid, writable pollfd (nfds = 1) and `timeout` a
    // valid timespec, both live across the call; a null sigmask leaves the
    // signal mask unchanged. An invalid `fd` is reported in revents, not UB.
    let rc = unsafe { libc::ppoll(&mut pfd, 1, &timeout, std::ptr::null()) };
    rc > 0 && (pfd.revents & libc::POLLIN) != 0
}

/// Puts the calling thread under SCHED_FIFO at `priority` (1..=99).
pub fn set_fifo_priority(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self() is the calling thread's live handle; `param`
    // is a valid sched_param that outlives the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::from_raw_os_error(rc))
    }
}

/// Pins the calling thread to `cpu` (EINVAL when `cpu` is not below
/// CPU_SETSIZE or not a CPU the thread may run on).
pub fn pin_to_cpu(cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::from_raw_os_error(libc::EINVAL));
    }
    // SAFETY: cpu_set_t is a plain bit array; all zeroes is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `cpu` < CPU_SETSIZE (checked above), so the bit is inside `set`.
    unsafe { libc::CPU_SET(cpu, &mut set) };
    // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t of the
    // size passed, live across the call.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Keeps every thread of this process off `cpu`, so that the loop pinned
/// there has it to itself: each thread in `/proc/self/task` gets the CPUs
/// the calling thread may use, less `cpu`, and threads started later
/// inherit that set from the thread that starts them (a thread that then
/// pins itself to `cpu`, as the loop does, still may). On a kernel without
/// full preemption a wake-up waits for whatever kernel code runs on its CPU
/// (another thread's system call, say); cyclictest's process has nothing
/// else that runs, and this gives servod's loop the same. Returns the
/// number of threads moved; `InvalidInput` when `cpu` is the only CPU
/// left. For start-up only: it reads `/proc` and allocates.
pub fn keep_threads_off_cpu(cpu: usize) -> io::Result<usize> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::from_raw_os_error(libc::EINVAL));
    }
    let size = std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: cpu_set_t is a plain bit array; all zeroes is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; `set` is a writable cpu_set_t of
    // the size passed, live across the call.
    if unsafe { libc::sched_getaffinity(0, size, &mut set) } != 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: `cpu` < CPU_SETSIZE (checked above), so the bit is inside `set`.
    unsafe { libc::CPU_CLR(cpu, &mut set) };
    // SAFETY: `set` is a valid cpu_set_t.
    if unsafe { libc::CPU_COUNT(&set) } == 0 {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CPU {cpu} is the only CPU this process may run on"),
        ));
    }
    let mut moved = 0;
    for entry in std::fs::read_dir("/proc/self/task")? {
        let Some(tid) = entry?
            .file_name()
            .to_str()
            .and_then(|name| name.parse::<libc::pid_t>().ok())
        else {
            continue;
        };
        // SAFETY: `set` is a valid cpu_set_t of the size passed, live across
        // the call; a thread id that has gone is reported as ESRCH.
        if unsafe { libc::sched_setaffinity(tid, size, &set) } == 0 {
            moved += 1;
        } else {
            let e = io::Error::last_os_error();
            // A thread that ended meanwhile needs no moving.
            if e.raw_os_error() != Some(libc::ESRCH) {
                return Err(e);
            }
        }
    }
    Ok(moved)
}

/// Locks all current and future pages in memory (`mlockall`).
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only and touches no memory of ours.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Touches `bytes` of stack so that its pages are resident before the loop
/// starts (with mlockall, they then stay).
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 4096;
    let mut block = [0u8; 64 * CHUNK];
    let n = bytes.min(block.len());
    for i in (0..n).step_by(CHUNK) {
        // Volatile so that the writes are not optimized away.
        // SAFETY: i < n <= block.len(), so the pointer is inside `block`,
        // which is live and exclusively borrowed here.
        unsafe { std::ptr::write_volatile(block.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&block);
}

/// Where Linux takes a CPU wake-up latency request (PM QoS,
/// Documentation/power/pm_qos_interface.rst).
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A held PM QoS CPU latency request: while the file stays open the kernel
/// keeps every CPU out of idle states whose exit latency exceeds the value,
/// so that a timer wakes the loop without a deep C-state's exit on the
/// way; dropping it (closing the file) withdraws the request. This is what
/// cyclictest does at its defaults (without `--laptop`).
#[derive(Debug)]
pub struct LatencyRequest {
    /// Kept open: closing it ends the request.
    _file: File,
    /// The value written, µs.
    us: u32,
}

impl LatencyRequest {
    /// Opens `path` write-only and writes `us` as one native-endian 32-bit
    /// integer, as cyclictest does (the kernel also takes a hex string; the
    /// binary form needs no parsing). Values above `i32::MAX` are EINVAL.
    pub fn hold(path: &Path, us: u32) -> io::Result<Self> {
        let value = i32::try_from(us).map_err(|_| io::Error::from_raw_os_error(libc::EINVAL))?;
        let mut file = OpenOptions::new().write(true).open(path)?;
        file.write_all(&value.to_ne_bytes())?;
        Ok(LatencyRequest { _file: file, us })
    }

    /// The value held, µs.
    pub fn us(&self) -> u32 {
        self.us
    }
}

/// Holds [`CPU_DMA_LATENCY`] at `us` (none: leaves it alone). Call before
/// the real-time thread starts and keep the result for the whole run. When
/// the file cannot be opened or written, a warning naming the file, the
/// value and the error number, and the run goes on without the request.
pub fn hold_cpu_dma_latency(us: Option<u32>) -> Option<LatencyRequest> {
    let us = us?;
    match LatencyRequest::hold(Path::new(CPU_DMA_LATENCY), us) {
        Ok(request) => {
            tracing::info!("holding {CPU_DMA_LATENCY} at {us} us for the run");
            Some(request)
        }
        Err(e) => {
            tracing::warn!(
                "cannot hold {CPU_DMA_LATENCY} at {us} us: {} ({e}); running without the \
                 request: the CPUs may sleep in deep idle states and wake the loop later \
                 (run as root, or install udev/80-cpu-dma-latency.rules for the servod group; \
                 realtime.cpu_dma_latency_us = -1 leaves the file alone)",
                errno_name(e.raw_os_error())
            );
            None
        }
    }
}

/// The symbolic name of the errors opening or writing the request can
/// give (the number otherwise: Display adds the text).
fn errno_name(errno: Option<i32>) -> &'static str {
    match errno {
        Some(libc::EACCES) => "EACCES",
        Some(libc::EPERM) => "EPERM",
        Some(libc::ENOENT) => "ENOENT",
        Some(libc::ENODEV) => "ENODEV",
        Some(libc::EROFS) => "EROFS",
        Some(libc::EINVAL) => "EINVAL",
        _ => "error",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_is_one_native_32_bit_integer_kept_open() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cpu_dma_latency");
        std::fs::write(&path, b"").unwrap();
        let request = LatencyRequest::hold(&path, 125).unwrap();
        assert_eq!(request.us(), 125);
        assert_eq!(std::fs::read(&path).unwrap(), 125i32.to_ne_bytes());
        drop(request);
        assert_eq!(std::fs::read(&path).unwrap().len(), 4);
    }

    #[test]
    fn a_missing_file_or_a_value_beyond_i32_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("absent");
        let e = LatencyRequest::hold(&missing, 0).unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::ENOENT));
        std::fs::write(&missing, b"").unwrap();
        let e = LatencyRequest::hold(&missing, u32::MAX).unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::EINVAL));
        assert!(std::fs::read(&missing).unwrap().is_empty());
        // None leaves the real file alone (nothing opened, nothing held).
        assert!(hold_cpu_dma_latency(None).is_none());
    }
}
