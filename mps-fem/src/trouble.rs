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
        let mut what = format!("step {} at t = {:.6} s: {e}", sim.step + 1, sim.time);
        if let (
            StepError::LeftDomain {
                pos, hi, max_speed, ..
            },
            Some(f),
        ) = (e, &sim.fluid)
        {
            let target = match sim.control {
                TimeControl::Courant { courant, .. } => Some(courant),
                TimeControl::Fixed(_) => None,
            };
            what.push_str(&diagnose_left_domain(
                pos,
                hi,
                *max_speed,
                sim.speed_estimate,
                sim.step_length(),
                f.params.l0,
                target,
            ));
        }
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

/// A fluid speed this many times the case's free-fall estimate
/// (sqrt(2 g H) + initial speed) is taken for a blown-up flow: a wall
/// jet reaches 2-3 times it, the wedge's spray root ~15 times its entry
/// speed.
pub const BLOWN_UP_SPEED: f64 = 20.0;

/// Why a particle left the domain and what to change: the flow blew up
/// (the fastest fluid particle above [`BLOWN_UP_SPEED`] times the case's
/// free-fall estimate `expected`), the step was too long for the flow
/// (that particle's Courant number u dt / l0 in the failed step of length
/// `dt` above the case's, `target`, or above one spacing a step for a
/// fixed dt), the particle flew out over the top (the domain is too short
/// for the spray) or it went through a wall or the floor (the wall's
/// pressure did not stop it in time). `pos` is the particle's position,
/// `hi` the grid's upper corner; the last axis is vertical.
pub fn diagnose_left_domain(
    pos: &[f64],
    hi: &[f64],
    max_speed: f64,
    expected: f64,
    dt: f64,
    l0: f64,
    target: Option<f64>,
) -> String {
    let c = max_speed * dt / l0;
    if max_speed > BLOWN_UP_SPEED * expected {
        return format!(
            "; the flow blew up: the fastest fluid particle ran at {max_speed:.3e} m/s, {:.0} times \
             the free-fall speed sqrt(2 g H) + initial speed = {expected:.3} m/s, and moved {c:.2} \
             dp in the step of {dt:.3e} s (usually particles crowded at an impact and shot apart, \
             or a step too long for a jet): keep the collision model on (mps.collision_distance), \
             lower `courant` or `dt` in [simulation], or set `retries = 3`",
            max_speed / expected
        );
    }
    let (limit, what) = match target {
        Some(t) => (t, format!("the case's Courant number {t}")),
        None => (1.0, "one spacing a step".to_string()),
    };
    let moved = format!("the fastest fluid particle moved {c:.2} dp in the step of {dt:.3e} s");
    let up = pos.len().saturating_sub(1);
    let over_top = pos.get(up).zip(hi.get(up)).is_some_and(|(p, h)| p > h);
    if c > limit {
        let lower = match target {
            Some(_) => "lower `courant` or `dt_max` in [simulation]",
            None => "lower `dt` in [simulation] (or let `courant = 0.5` choose it)",
        };
        format!(
            "; {moved}, more than {what}: the step is too long for the flow (a jet or a collision \
             sped particles up faster than the step follows): {lower}, or set `retries = 3`"
        )
    } else if over_top {
        format!(
            "; it flew out over the top ({moved}, within {what}): raise [domain] top_margin or \
             make the tank taller"
        )
    } else {
        format!(
            "; it went through a wall or the floor ({moved}, within {what}, but a wall impact \
             can still carry a particle through the wall's layers before their pressure stops \
             it): lower `courant` (0.5 or less) or `dt_max`, keep the collision model on \
             (mps.collision_distance), or set `retries = 3`"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::diagnose_left_domain;

    #[test]
    fn a_fast_step_a_spray_over_the_top_and_a_wall_impact_are_told_apart() {
        let hi = [4.08, 12.04];
        // 15 m/s over 1e-3 s at dp = 0.01: 1.5 dp, above Courant 0.7.
        let fast = diagnose_left_domain(&[4.09, 0.1], &hi, 15.0, 6.3, 1e-3, 0.01, Some(0.7));
        assert!(
            fast.contains("moved 1.50 dp") && fast.contains("too long for the flow"),
            "{fast}"
        );
        assert!(
            fast.contains("lower `courant`") && fast.contains("retries"),
            "{fast}"
        );
        // 2 m/s: 0.2 dp, within Courant 0.5; out over the top.
        let top = diagnose_left_domain(&[1.0, 12.1], &hi, 2.0, 6.3, 1e-3, 0.01, Some(0.5));
        assert!(
            top.contains("moved 0.20 dp") && top.contains("over the top"),
            "{top}"
        );
        assert!(
            top.contains("top_margin") && !top.contains("too long"),
            "{top}"
        );
        // The 1 m dam break at Courant 0.7: through the right wall at 0.70 dp.
        let wall =
            diagnose_left_domain(&[4.083, 0.097], &hi, 19.53, 6.3, 3.584e-4, 0.01, Some(0.7));
        assert!(
            wall.contains("moved 0.70 dp") && wall.contains("through a wall"),
            "{wall}"
        );
        assert!(
            wall.contains("0.5 or less") && !wall.contains("top_margin"),
            "{wall}"
        );
        // The collision model off: 5e10 m/s in a step collapsed to keep
        // Courant 0.2; a blow-up, not a spray over the top.
        let up = diagnose_left_domain(
            &[0.4, 1.87],
            &[0.64, 0.91],
            5.3e10,
            2.4,
            2.7e-14,
            0.00365,
            Some(0.2),
        );
        assert!(
            up.contains("the flow blew up") && up.contains("collision model"),
            "{up}"
        );
        assert!(!up.contains("top_margin"), "{up}");
        // A fixed dt is held to one spacing a step.
        let fixed = diagnose_left_domain(&[1.0, -0.1], &hi, 9.0, 6.3, 1e-3, 0.01, None);
        assert!(fixed.contains("within one spacing a step"), "{fixed}");
        let fixed = diagnose_left_domain(&[1.0, -0.1], &hi, 11.0, 6.3, 1e-3, 0.01, None);
        assert!(
            fixed.contains("more than one spacing a step") && fixed.contains("lower `dt`"),
            "{fixed}"
        );
    }
}
