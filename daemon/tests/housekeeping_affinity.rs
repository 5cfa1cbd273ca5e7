//! `rt_sys::keep_threads_off_cpu` (servod's threads kept off the loop's
//! CPU with `realtime.cpu`), in a process of its own: it changes the
//! affinity of every thread of the test binary, so this file holds this
//! one test.

use servod::run::rt_sys::keep_threads_off_cpu;

/// The CPUs thread `tid` (0: the calling one) may run on.
fn cpus_of(tid: libc::pid_t) -> Vec<usize> {
    // SAFETY: cpu_set_t is a plain bit array; all zeroes is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a writable cpu_set_t of the size passed.
    let rc = unsafe { libc::sched_getaffinity(tid, std::mem::size_of_val(&set), &mut set) };
    assert_eq!(rc, 0, "{}", std::io::Error::last_os_error());
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: every index is below CPU_SETSIZE.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

#[test]
fn every_thread_but_the_ones_started_after_leave_the_cpu() {
    let allowed = cpus_of(0);
    let cpu = *allowed.last().unwrap();
    // A thread that already runs, as the rig's and the NMT master's do.
    let (tid_tx, tid_rx) = std::sync::mpsc::channel();
    let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
    let earlier = std::thread::spawn(move || {
        // SAFETY: gettid has no arguments and cannot fail.
        tid_tx.send(unsafe { libc::gettid() }).unwrap();
        stop_rx.recv().ok();
    });
    let earlier_tid = tid_rx.recv().unwrap();
    let result = keep_threads_off_cpu(cpu);
    if allowed.len() == 1 {
        // Nowhere to move them: an error that names the CPU, nothing moved.
        let e = result.unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(e.to_string().contains(&format!("CPU {cpu}")), "{e}");
        assert_eq!(cpus_of(earlier_tid), allowed);
    } else {
        let rest: Vec<usize> = allowed.iter().copied().filter(|&c| c != cpu).collect();
        // This thread, the harness's, the earlier one: at least three.
        assert!(result.unwrap() >= 3);
        assert_eq!(cpus_of(0), rest);
        assert_eq!(cpus_of(earlier_tid), rest);
        // A thread started later inherits the set.
        let later = std::thread::spawn(|| cpus_of(0)).join().unwrap();
        assert_eq!(later, rest);
    }
    // A CPU beyond any cpu_set_t.
    let e = keep_threads_off_cpu(libc::CPU_SETSIZE as usize).unwrap_err();
    assert_eq!(e.raw_os_error(), Some(libc::EINVAL));
    stop_tx.send(()).unwrap();
    earlier.join().unwrap();
}
