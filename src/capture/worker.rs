//! The morph and its report, run in a background thread after each capture so the screen
//! never waits: the capture loop submits the points so far, and picks up the newest
//! result when it is ready. Stale jobs (points that changed since) are skipped.

use super::outputs::{SessionOutputs, session_outputs};
use super::session::Session;
use crate::model::Canonical;
use crate::morph::MorphError;
use crate::morph::skin::{SkinOptions, SkinRbf};
use crate::report::{Finish, Input, MorphRun, morph_input_to};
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
    /// Also make the session's output files from this morph (the session as it is now).
    pub outputs: Option<Box<Session>>,
}

/// Why there is no fit: the morph's own reasons, kept apart so the screen can say what is
/// still needed.
#[derive(Clone, Debug, PartialEq)]
pub enum NoFit {
    /// Too few markers yet.
    TooFewMarkers {
        /// Taken so far.
        taken: usize,
        /// The least the morph takes.
        need: usize,
        /// Groups of landmarks it cannot do without, one of each (`l_fore_toe or r_fore_toe`).
        missing: Vec<String>,
    },
    /// Too few measurements yet: one of these sizes the animal.
    TooFewMeasurements {
        /// What would do.
        missing: Vec<String>,
    },
    /// Anything else (the markers' shape, a contradiction in the sheet, ...), as said.
    Failed(String),
}

impl NoFit {
    fn of(e: &anyhow::Error) -> NoFit {
        let morph =
            e.downcast_ref::<MorphError>().or_else(|| match e
                .downcast_ref::<crate::morph::sheet_fit::SheetFitError>()
            {
                Some(crate::morph::sheet_fit::SheetFitError::Morph(m)) => Some(m),
                _ => None,
            });
        match morph {
            Some(MorphError::TooFewMarkers {
                taken,
                need,
                missing,
            }) => NoFit::TooFewMarkers {
                taken: *taken,
                need: *need,
                missing: missing.clone(),
            },
            Some(MorphError::TooFewMeasurements { missing }) => NoFit::TooFewMeasurements {
                missing: missing.clone(),
            },
            _ => NoFit::Failed(format!("{e:#}")),
        }
    }

    /// What the operator reads: what is still needed for a fit.
    pub fn advice(&self) -> String {
        match self {
            NoFit::TooFewMarkers {
                taken,
                need,
                missing,
            } => {
                let mut parts = Vec::new();
                if taken < need {
                    parts.push(format!("{} more marker(s) (at least {need})", need - taken));
                }
                if !missing.is_empty() {
                    parts.push(missing.join(", "));
                }
                format!("no fit yet: needs {}", parts.join(" and "))
            }
            NoFit::TooFewMeasurements { missing } => {
                format!("no fit yet: needs one of {}", missing.join(", "))
            }
            NoFit::Failed(why) => format!("no fit: {why}"),
        }
    }
}

/// A finished morph.
pub struct Outcome {
    /// The job's generation.
    pub generation: u64,
    /// The morph and report, or why it could not run yet.
    pub result: Result<Box<MorphRun>, NoFit>,
    /// The output files, when the job asked for them.
    pub outputs: Option<Result<SessionOutputs, String>>,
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
            let rbf = SkinRbf::new(&canonical, SkinOptions::morph(&canonical));
            while let Ok(first) = inbox.recv() {
                // Only the newest points matter, but every request for the outputs is run
                // (it carries the session it is to be written for).
                let mut queue = vec![first];
                loop {
                    match inbox.try_recv() {
                        Ok(job) => queue.push(job),
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => return,
                    }
                }
                let last = queue.len() - 1;
                for (k, job) in queue.into_iter().enumerate() {
                    if job.outputs.is_none() && k != last {
                        continue;
                    }
                    let t = Instant::now();
                    let result = match &rbf {
                        Ok(rbf) => morph_input_to(
                            &canonical,
                            rbf,
                            &job.input,
                            "capture",
                            0.0,
                            if job.outputs.is_some() {
                                Finish::Settled
                            } else {
                                Finish::Preview
                            },
                        )
                        .map(Box::new)
                        .map_err(|e| NoFit::of(&e)),
                        Err(e) => Err(NoFit::Failed(format!(
                            "cannot build the skin interpolants: {e}"
                        ))),
                    };
                    let outputs = job.outputs.as_ref().map(|session| match (&rbf, &result) {
                        (Ok(rbf), Ok(run)) => {
                            session_outputs(&canonical, rbf, session, run, "canter capture")
                                .map_err(|e| format!("{e:#}"))
                        }
                        (_, Err(why)) => Err(why.advice()),
                        (Err(e), _) => Err(format!("cannot build the skin interpolants: {e}")),
                    });
                    let out = Outcome {
                        generation: job.generation,
                        result,
                        outputs,
                        ms: t.elapsed().as_secs_f64() * 1e3,
                    };
                    if outbox.send(out).is_err() {
                        return;
                    }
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

    /// The morphs finished since the last call, oldest first.
    pub fn finished(&self) -> Vec<Outcome> {
        self.results.try_iter().collect()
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
