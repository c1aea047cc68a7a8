//! Numerical trouble in a step, caught before anything is written: a NaN
//! or infinite pressure or position, a particle leaving the domain, a PPE
//! that keeps missing its tolerance (`mps.ppe_miss_limit`), an exploding
//! structure. Each is a [`StepError`] naming the particle or body; the run
//! either stops there (the last checkpoint stays the last good state) or,
//! with `simulation.retries = n`, goes back to the start of the last
//! [`WINDOW`] steps and redoes them with dt/2, then dt/4, ... dt/2^n.
//! Trouble usually shows a few steps after its cause (a particle pushed
//! through a wall leaves the domain later), hence a window, not a step.
//!
//! The window's start is kept as a checkpoint in memory (the dynamic state
//! only, about 100 bytes a particle, every [`WINDOW`] steps), so a retry
//! restores exactly what a resume would; the caller cuts its CSVs back.
//! In a decomposed run each rank keeps its own particles and the ranks,
//! which agree on the trouble, rewind together
//! ([`Simulation::snapshot`], [`Simulation::rewind`]).

use crate::checkpoint::Header;
use crate::fluid::StepError;
use crate::state::{Simulation, TimeControl};

/// Steps of the case's dt in a retry window.
pub const WINDOW: u64 = 10;

/// The retry state of a run. Time is cut into intervals of [`WINDOW`]
/// case steps dt0; an interval at level k is taken as WINDOW 2^k steps of
/// dt0 / 2^k.
/// Trouble redoes its interval from the start one level finer (up to
/// `simulation.retries`); after an interval that went through, the next
/// one is a level coarser, so dt grows back to dt0 on the same time grid.
#[derive(Default)]
pub struct Retry {
    /// The state at the start of the current interval (a checkpoint).
    snapshot: Vec<u8>,
    /// Halvings of the current interval.
    level: u32,
    /// Steps of the current interval still to take.
    left: u64,
    /// The interval's length, dt0.
    dt0: f64,
}

/// What to do after a failed step.
pub enum Verdict {
    /// Retried: the state is back at the interval's start; log this line.
    Retry(String),
    /// Out of retries (or none allowed): stop with this message.
    Stop(String),
}

impl Retry {
    /// Whether shorter steps are under way (no checkpoint then: their
    /// state is off the case's step grid).
    pub fn busy(&self) -> bool {
        self.level > 0 || self.left > 0
    }

    /// Before a step: at an interval's start, keeps the state and sets the
    /// interval's level (and returns true: the caller notes its CSV
    /// lengths); inside one, holds its step length.
    pub fn before_step<const D: usize>(&mut self, sim: &mut Simulation<D>) -> Result<bool, String> {
        if sim.retries == 0 {
            return Ok(false);
        }
        let start = self.left == 0;
        if self.left == 0 {
            if self.level > 0 {
                self.level -= 1;
            } else {
                self.dt0 = match sim.control {
                    TimeControl::Fixed(dt) => dt,
                    TimeControl::Courant { .. } => sim.dt,
                };
            }
            if self.level == 0 {
                if let TimeControl::Fixed(dt) = sim.control {
                    sim.dt = dt;
                }
            }
            let h = Header {
                dimension: D as u64,
                ..Header::default()
            };
            self.snapshot = sim.snapshot(&h)?;
            self.left = WINDOW << self.level;
        }
        if self.level > 0 {
            sim.dt = self.dt0 / (1u64 << self.level) as f64;
        }
        Ok(start)
    }

    /// After a step that went through.
    pub fn after_step<const D: usize>(&mut self, sim: &Simulation<D>) {
        if sim.retries > 0 {
            self.left -= 1;
        }
    }

    /// After a failed step: back to the interval's start, one level finer,
    /// or the stop message naming the step and the trouble.
    pub fn on_trouble<const D: usize>(
        &mut self,
        sim: &mut Simulation<D>,
        e: &StepError,
    ) -> Verdict {
        let what = format!("step {} at t = {:.6} s: {e}", sim.step + 1, sim.time);
        if self.level >= sim.retries {
            let tried = if sim.retries == 0 {
                String::new()
            } else {
                format!(
                    " (after {} retries, the last with dt/{})",
                    sim.retries,
                    1u64 << sim.retries
                )
            };
            return Verdict::Stop(format!("{what}{tried}"));
        }
        if let Err(er) = sim.rewind(&self.snapshot) {
            return Verdict::Stop(format!(
                "{what}; the interval's start could not be restored: {er}"
            ));
        }
        self.level += 1;
        self.left = WINDOW << self.level;
        sim.dt = self.dt0 / (1u64 << self.level) as f64;
        sim.counters.retried_steps += 1;
        Verdict::Retry(format!(
            "trouble at {what}; going back to t = {:.6} s (step {}) and retrying with dt/{} = {:.3e} s \
             (retry {} of {})",
            sim.time,
            sim.step,
            1u64 << self.level,
            sim.dt,
            self.level,
            sim.retries
        ))
    }
}
