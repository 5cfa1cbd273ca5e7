//! The few Linux calls of the real-time thread, each wrapped once: the
//! monotonic clock, absolute sleeps, SCHED_FIFO, CPU pinning, mlockall and
//! ppoll. Nothing here allocates.

use std::io;
use std::os::fd::RawFd;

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
