//! Every integrator written in one form, so the integrate stage runs them all with one loop.
//!
//! A step from `(x0, v0)` with start acceleration `a0 = F(x0, v0) / m` (the force stages'
//! first pass) solves for one unknown acceleration `a`:
//!
//! ```text
//! predictor  xp = x0 + px_v dt v0 + px_a dt^2 a0,   vp = v0 + pv_a dt a0
//! force at   xf = xp + cx dt^2 a,                    vf = vp + cv tv a
//! solve      m a = F(xf, vf)
//! finish     AtSolve: x1 = xf, v1 = vf
//!            Drift:   v1 = vf, x1 = x0 + dt v1
//!            Kick:    x1 = xf, v1 = v0 + dt a
//! ```
//!
//! (`tv = dt`, or the staggered kick length `(dt_prev + dt)/2`.) With `cx = cv = 0` the
//! "solve" is one force evaluation at the predicted state; otherwise it is Newton's method
//! (linear forces converge in one step).
//!
//! | method | px_v | px_a | pv_a | cx | cv | finish |
//! |---|---|---|---|---|---|---|
//! | symplectic Euler, position first | 1 | 0 | 0 | 0 | 0 | Kick |
//! | central differencing = Newmark(0, 1/2) | 1 | 1/2 | 1/2 | 0 | 1/2 | AtSolve |
//! | Newmark(beta, gamma) | 1 | 1/2 - beta | 1 - gamma | beta | gamma | AtSolve |
//! | backward Euler | 1 | 0 | 0 | 1 | 1 | AtSolve |
//! | mixed implicit/explicit | 0 | 0 | 0 | 0 | 1 | Drift |
//! | staggered implicit/explicit | 0 | 0 | 0 | 0 | 1 (tv = kick) | Drift |
//!
//! Forward Euler, symplectic Euler (velocity first) and staggered symplectic Euler need only
//! the start acceleration and are [`Scheme::Explicit`].

use glam::{DVec2, Vec3};

use super::staggered::kick_length;

use super::Integrator;
use super::newmark::{CENTRAL_DIFFERENCING, IMPLICIT_COMPROMISE, TRAPEZOIDAL};

/// How the step ends once `a` is known.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Finish {
    /// `x1 = xf`, `v1 = vf`.
    AtSolve,
    /// `v1 = vf`, `x1 = x0 + dt v1` (explicit in position).
    Drift,
    /// `x1 = xf`, `v1 = v0 + dt a`.
    Kick,
}

/// The methods that use the start acceleration only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExplicitMethod {
    /// [`super::forward_euler`].
    ForwardEuler,
    /// [`super::symplectic_euler`].
    SymplecticEuler,
    /// [`super::staggered_symplectic_euler`].
    Staggered,
}

/// Coefficients of the uniform form (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveForm {
    /// Predictor: `dt v0` coefficient in position.
    pub px_v: f32,
    /// Predictor: `dt^2 a0` coefficient in position.
    pub px_a: f32,
    /// Predictor: `dt a0` coefficient in velocity.
    pub pv_a: f32,
    /// `dt^2 a` coefficient of the force's position.
    pub cx: f32,
    /// `tv a` coefficient of the force's velocity.
    pub cv: f32,
    /// How the step ends.
    pub finish: Finish,
    /// The velocity time `tv` is the staggered kick length.
    pub staggered: bool,
}

impl SolveForm {
    /// One force evaluation at the predicted state, no iteration (`cx = cv = 0`).
    #[must_use]
    pub fn is_explicit(&self) -> bool {
        self.cx == 0.0 && self.cv == 0.0
    }

    /// The predictor `(xp, vp)` from the start state and acceleration.
    #[must_use]
    #[inline]
    pub fn predict(&self, x0: Vec3, v0: Vec3, a0: Vec3, dt: f32) -> (Vec3, Vec3) {
        (
            x0 + self.px_v * dt * v0 + self.px_a * dt * dt * a0,
            v0 + self.pv_a * dt * a0,
        )
    }

    /// `(cx dt^2, cv tv)`: how far the force's position and velocity move per unit of `a`;
    /// `last` is the particle's previous step length (staggered kick).
    #[must_use]
    #[inline]
    pub fn coefficients(&self, dt: f32, last: f32) -> (f32, f32) {
        let tv = if self.staggered {
            kick_length(last, dt)
        } else {
            dt
        };
        (self.cx * dt * dt, self.cv * tv)
    }

    /// The final `(x1, v1)` once `a` is known, from the start state and the force's state
    /// `(xf, vf)`.
    #[must_use]
    #[inline]
    pub fn finish(&self, x0: Vec3, v0: Vec3, xf: Vec3, vf: Vec3, a: Vec3, dt: f32) -> (Vec3, Vec3) {
        match self.finish {
            Finish::AtSolve => (xf, vf),
            Finish::Drift => (x0 + dt * vf, vf),
            Finish::Kick => (xf, v0 + dt * a),
        }
    }

    /// Whether the start acceleration `a0` enters the predictor.
    #[must_use]
    pub fn uses_start_acceleration(&self) -> bool {
        self.px_a != 0.0 || self.pv_a != 0.0
    }
}

/// A method in the uniform form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scheme {
    /// Closed-form update from the start acceleration.
    Explicit(ExplicitMethod),
    /// Solve for `a` (see the module docs).
    Solve(SolveForm),
}

impl Scheme {
    /// The uniform form of an integrator.
    #[must_use]
    pub fn of(integrator: Integrator) -> Self {
        let newmark = |(beta, gamma): (f32, f32)| {
            Scheme::Solve(SolveForm {
                px_v: 1.0,
                px_a: 0.5 - beta,
                pv_a: 1.0 - gamma,
                cx: beta,
                cv: gamma,
                finish: Finish::AtSolve,
                staggered: false,
            })
        };
        let velocity_implicit = |staggered| {
            Scheme::Solve(SolveForm {
                px_v: 0.0,
                px_a: 0.0,
                pv_a: 0.0,
                cx: 0.0,
                cv: 1.0,
                finish: Finish::Drift,
                staggered,
            })
        };
        match integrator {
            Integrator::ForwardEuler => Scheme::Explicit(ExplicitMethod::ForwardEuler),
            Integrator::SymplecticEuler => Scheme::Explicit(ExplicitMethod::SymplecticEuler),
            Integrator::StaggeredSymplecticEuler => Scheme::Explicit(ExplicitMethod::Staggered),
            Integrator::SymplecticEulerPositionFirst => Scheme::Solve(SolveForm {
                px_v: 1.0,
                px_a: 0.0,
                pv_a: 0.0,
                cx: 0.0,
                cv: 0.0,
                finish: Finish::Kick,
                staggered: false,
            }),
            Integrator::CentralDifferencing => newmark(CENTRAL_DIFFERENCING),
            Integrator::Trapezoidal => newmark(TRAPEZOIDAL),
            Integrator::Newmark { beta, gamma } => newmark((beta, gamma)),
            Integrator::ImplicitCompromise => newmark(IMPLICIT_COMPROMISE),
            Integrator::BackwardEuler => Scheme::Solve(SolveForm {
                px_v: 1.0,
                px_a: 0.0,
                pv_a: 0.0,
                cx: 1.0,
                cv: 1.0,
                finish: Finish::AtSolve,
                staggered: false,
            }),
            Integrator::ImplicitVelocity => velocity_implicit(false),
            Integrator::StaggeredImplicitVelocity => velocity_implicit(true),
        }
    }

    /// One step of the method on the scalar linear test problem `x'' = -omega2 x - rate v`
    /// (unit mass), in f64, with the solve done exactly: the amplification matrix's action.
    /// For the staggered methods `v` is the half-step velocity and the step length is constant.
    #[must_use]
    pub fn linear_step(&self, x: f64, v: f64, dt: f64, omega2: f64, rate: f64) -> (f64, f64) {
        let acc = |x: f64, v: f64| -omega2 * x - rate * v;
        match *self {
            Scheme::Explicit(ExplicitMethod::ForwardEuler) => (x + dt * v, v + dt * acc(x, v)),
            Scheme::Explicit(ExplicitMethod::SymplecticEuler | ExplicitMethod::Staggered) => {
                let v1 = v + dt * acc(x, v);
                (x + dt * v1, v1)
            }
            Scheme::Solve(s) => {
                let a0 = acc(x, v);
                let xp = x + f64::from(s.px_v) * dt * v + f64::from(s.px_a) * dt * dt * a0;
                let vp = v + f64::from(s.pv_a) * dt * a0;
                let cx = f64::from(s.cx) * dt * dt;
                let cv = f64::from(s.cv) * dt;
                // a = -omega2 (xp + cx a) - rate (vp + cv a)
                let a = acc(xp, vp) / (1.0 + omega2 * cx + rate * cv);
                let (xf, vf) = (xp + cx * a, vp + cv * a);
                match s.finish {
                    Finish::AtSolve => (xf, vf),
                    Finish::Drift => (x + dt * vf, vf),
                    Finish::Kick => (xf, v + dt * a),
                }
            }
        }
    }

    /// The amplification matrix `G` of one step on the linear test problem: `(x1, v1) = G
    /// (x0, v0)`, as its columns.
    #[must_use]
    pub fn amplification(&self, dt: f64, omega2: f64, rate: f64) -> [DVec2; 2] {
        let (a, b) = self.linear_step(1.0, 0.0, dt, omega2, rate);
        let (c, d) = self.linear_step(0.0, 1.0, dt, omega2, rate);
        [DVec2::new(a, b), DVec2::new(c, d)]
    }

    /// Spectral radius of [`Scheme::amplification`]: the amplitude factor per step.
    #[must_use]
    pub fn spectral_radius(&self, dt: f64, omega2: f64, rate: f64) -> f64 {
        let [c0, c1] = self.amplification(dt, omega2, rate);
        // G = [[a, b], [c, d]] by columns; the discriminant in the form free of cancellation,
        // ((a - d)/2)^2 + b c, keeps eigenvalues near 1 exact at tiny steps.
        let (a, c, b, d) = (c0.x, c0.y, c1.x, c1.y);
        let half_trace = 0.5 * (a + d);
        let disc = (0.5 * (a - d)).powi(2) + b * c;
        if disc < 0.0 {
            (a * d - b * c).max(0.0).sqrt()
        } else {
            half_trace.abs() + disc.sqrt()
        }
    }
}
