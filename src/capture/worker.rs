//! The morph and its report, run in a background thread after each capture so the screen
//! never waits: the capture loop submits the points so far, and picks up the newest
//! result when it is ready. Stale jobs (points that changed since) are skipped.

use crate::model::Canonical;
use crate::morph::skin::{SkinOptions, SkinRbf};
use crate::report::{Input, MorphRun, morph_input};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::thread::JoinHandle;
use std::time::Instant;

/// A morph to run.
#[derive(Clone, Debug)]
pub struct Job {
    /// Increasing with every submission; results carry it back.
    pub generation: u64,
    /// What to morph to.
    pub input: Input,
}

/// A finished morph.
pub struct Outcome {
    /// The job's generation.
    pub generation: u64,
    /// The morph and report, or why it could not run yet.
    pub result: Result<Box<MorphRun>, String>,
    /// Wall time, milliseconds.
    pub ms: f64,
}

/// The background morph thread.
pub struct Worker {
    jobs: Option<Sender<Job>>,
    results: Receiver<Outcome>,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the thread; it builds the skin interpolants of `canonical` first.
    pub fn spawn(canonical: Arc<Canonical>) -> Worker {
        let (jobs, inbox) = channel::<Job>();
        let (outbox, results) = channel::<Outcome>();
        let handle = std::thread::spawn(move || {
            let rbf = SkinRbf::new(&canonical, SkinOptions::paper(&canonical));
            while let Ok(mut job) = inbox.recv() {
                // Only the newest points matter.
                loop {
                    match inbox.try_recv() {
                        Ok(newer) => job = newer,
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => return,
                    }
                }
                let t = Instant::now();
                let result = match &rbf {
                    Ok(rbf) => morph_input(&canonical, rbf, &job.input, "capture", 0.0)
                        .map(Box::new)
                        .map_err(|e| format!("{e:#}")),
                    Err(e) => Err(format!("cannot build the skin interpolants: {e}")),
                };
                let out = Outcome {
                    generation: job.generation,
                    result,
                    ms: t.elapsed().as_secs_f64() * 1e3,
                };
                if outbox.send(out).is_err() {
                    return;
                }
            }
        });
        Worker {
            jobs: Some(jobs),
            results,
            handle: Some(handle),
        }
    }

    /// Queues a morph.
    pub fn submit(&self, job: Job) {
        if let Some(j) = &self.jobs {
            let _ = j.send(job);
        }
    }

    /// The newest finished morph, if any arrived since the last call.
    pub fn latest(&self) -> Option<Outcome> {
        let mut last = None;
        while let Ok(o) = self.results.try_recv() {
            last = Some(o);
        }
        last
    }

    /// Waits for the result of `generation` (for the final outputs and tests).
    pub fn wait_for(&self, generation: u64) -> Option<Outcome> {
        while let Ok(o) = self.results.recv() {
            if o.generation >= generation {
                return Some(o);
            }
        }
        None
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
