//! Waiting for messages: blocking on an iceoryx2 event (default) or polling (`--spin`), with
//! deadlines on CLOCK_MONOTONIC, and the shutdown flag every loop checks.

use crate::service::{context, Error, EventFactory, Ipc};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::FileDescriptorBased;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Longest single block, so a loop notices a shutdown request within this time even when the
/// signal does not interrupt the wait.
pub const MAX_BLOCK: Duration = Duration::from_millis(50);

/// Set by SIGTERM or SIGINT; processes finish the message in hand, then leave their loop.
#[derive(Clone)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    pub fn install() -> Result<Self, Error> {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            signal_hook::flag::register(sig, flag.clone()).map_err(context(format!("installing the handler of signal {sig}")))?;
        }
        Ok(Shutdown(flag))
    }

    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Where a process is woken: the listener of its role's event service, or nothing when polling.
pub struct Inbox {
    listener: Option<Listener<Ipc>>,
}

impl Inbox {
    pub fn new(events: &EventFactory, spin: bool) -> Result<Self, Error> {
        let listener = if spin { None } else { Some(events.listener_builder().create().map_err(context("creating a listener"))?) };
        Ok(Inbox { listener })
    }

    /// Blocks until notified, `deadline_ns` (CLOCK_MONOTONIC) or [`MAX_BLOCK`], whichever is
    /// first; when polling it only yields the CPU (the chain may share one core). Spurious
    /// returns are fine: callers re-check their subscribers, the clock and the shutdown flag.
    ///
    /// The wait is a `ppoll` on the listener's file descriptor, then a non-blocking drain: the
    /// listener's own timed wait switches the socket between blocking modes on every call (five
    /// more system calls per wake-up), and a WaitSet would tie every process loop to a borrow of
    /// the listener. A signal interrupts `ppoll` at once.
    pub fn wait(&self, deadline_ns: Option<u64>) -> Result<(), Error> {
        let Some(l) = &self.listener else {
            std::thread::yield_now();
            return Ok(());
        };
        let left = deadline_ns.map_or(MAX_BLOCK, |d| Duration::from_nanos(d.saturating_sub(crate::now_ns())).min(MAX_BLOCK));
        if left.is_zero() {
            return Ok(());
        }
        // SAFETY: the descriptor belongs to the listener, which outlives this call.
        let fd = unsafe { l.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec { tv_sec: left.as_secs() as libc::time_t, tv_nsec: left.subsec_nanos() as libc::c_long };
        // SAFETY: one valid pollfd, a valid timeout, no signal mask change.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if r < 0 && std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR) {
            return Err(Error(format!("waiting on the listener: {}", std::io::Error::last_os_error())));
        }
        if r > 0 {
            l.try_wait(|_| {}).map_err(context("draining the listener"))?;
        }
        Ok(())
    }

    /// Polls `poll` until it yields a value, the deadline passes (`Ok(None)`) or a shutdown is
    /// requested (`Ok(None)` too; the caller checks [`Shutdown::requested`]).
    pub fn until<T>(&self, deadline_ns: Option<u64>, stop: &Shutdown, mut poll: impl FnMut() -> Result<Option<T>, Error>) -> Result<Option<T>, Error> {
        loop {
            if let Some(v) = poll()? {
                return Ok(Some(v));
            }
            if stop.requested() || deadline_ns.is_some_and(|d| crate::now_ns() >= d) {
                return Ok(None);
            }
            self.wait(deadline_ns)?;
        }
    }
}

/// Wakes a peer's [`Inbox`]; does nothing when the run polls.
pub struct Doorbell {
    notifier: Option<Notifier<Ipc>>,
}

impl Doorbell {
    pub fn new(events: &EventFactory, spin: bool) -> Result<Self, Error> {
        let notifier = if spin { None } else { Some(events.notifier_builder().create().map_err(context("creating a notifier"))?) };
        Ok(Doorbell { notifier })
    }

    pub fn ring(&self) -> Result<(), Error> {
        match &self.notifier {
            Some(n) => n.notify().map(|_| ()).map_err(context("notifying")),
            None => Ok(()),
        }
    }
}
