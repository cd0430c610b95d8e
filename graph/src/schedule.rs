//! Noise schedules and per-step DDPM coefficients (docs/spec-notes.md section 6).
//!
//! The denoisers take the log-SNR as their time input. One step maps (x, x0) to
//! `x_next = x_coef * x + x0_coef * x0 + noise_std * N(0, 1)`, with
//! `c = -expm1(log_snr(t) - log_snr(t_next))`,
//! `mean = alpha(t_next) * (x * (1 - c) / alpha(t) + c * x0)` and
//! `var = sigma(t_next)^2 * c` (no noise on the last step).

/// The official log-SNR schedules.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Schedule {
    /// `-ln(expm1(1e-4 + 10 t^2))` (official default).
    Linear,
    /// `-ln(max(cos((t + 0.008) / 1.008 * pi / 2)^-2 - 1, 1e-5))`.
    Cosine,
}

impl std::str::FromStr for Schedule {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "linear" => Ok(Schedule::Linear),
            "cosine" => Ok(Schedule::Cosine),
            other => Err(crate::Error::UnknownChoice {
                what: "noise schedule",
                value: other.to_string(),
                choices: "expected linear or cosine".into(),
            }),
        }
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl Schedule {
    pub fn log_snr(self, t: f64) -> f64 {
        match self {
            Schedule::Linear => -(1e-4 + 10.0 * t * t).exp_m1().ln(),
            Schedule::Cosine => {
                let c = ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos();
                -(c.powi(-2) - 1.0).max(1e-5).ln()
            }
        }
    }

    /// sqrt(sigmoid(log_snr)).
    pub fn alpha(self, t: f64) -> f64 {
        sigmoid(self.log_snr(t)).sqrt()
    }

    /// sqrt(sigmoid(-log_snr)).
    pub fn sigma(self, t: f64) -> f64 {
        sigmoid(-self.log_snr(t)).sqrt()
    }

    /// The `steps` steps of a sampling run: times linspace(1, 0, steps + 1), pairwise.
    pub fn steps(self, steps: usize) -> Vec<Step> {
        (0..steps)
            .map(|i| {
                let t = 1.0 - i as f64 / steps as f64;
                let t_next = 1.0 - (i + 1) as f64 / steps as f64;
                self.step(t, t_next.max(0.0))
            })
            .collect()
    }

    /// DDIM coefficients from `t` to `t_next`: eps = (x - alpha x0) / max(sigma, 1e-8),
    /// x_next = alpha_next x0 + sigma_next eps (no noise).
    pub fn ddim_step(self, t: f64, t_next: f64) -> Step {
        let (alpha, sigma) = (self.alpha(t), self.sigma(t));
        let (alpha_next, sigma_next) = (self.alpha(t_next), self.sigma(t_next));
        let x_coef = sigma_next / sigma.max(1e-8);
        Step { t, t_next, log_snr: self.log_snr(t), x_coef, x0_coef: alpha_next - alpha * x_coef, noise_std: 0.0 }
    }

    /// Coefficients of the step from `t` to `t_next`.
    pub fn step(self, t: f64, t_next: f64) -> Step {
        let log_snr = self.log_snr(t);
        let log_snr_next = self.log_snr(t_next);
        let (alpha, alpha_next, sigma_next) = (self.alpha(t), self.alpha(t_next), self.sigma(t_next));
        let c = -(log_snr - log_snr_next).exp_m1();
        let var = sigma_next * sigma_next * c;
        Step {
            t,
            t_next,
            log_snr,
            x_coef: alpha_next * (1.0 - c) / alpha,
            x0_coef: alpha_next * c,
            noise_std: if t_next > 0.0 { var.sqrt() } else { 0.0 },
        }
    }
}

/// One DDPM step's per-step values (what a static command graph reads each replay).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub t: f64,
    pub t_next: f64,
    /// Time input of the denoiser.
    pub log_snr: f64,
    pub x_coef: f64,
    pub x0_coef: f64,
    /// Standard deviation of the added noise (0 on the last step).
    pub noise_std: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_schedule_endpoints() {
        let s = Schedule::Linear;
        // t = 0: -ln(expm1(1e-4)) = -ln(1.00005e-4) = 9.2103...
        assert!((s.log_snr(0.0) - 9.210290371).abs() < 1e-6);
        // t = 1: -ln(e^10.0001 - 1), essentially -10.0001.
        assert!((s.log_snr(1.0) + 10.000054601).abs() < 1e-6, "{}", s.log_snr(1.0));
        for t in [0.0, 0.3, 0.7, 1.0] {
            let (a, g) = (s.alpha(t), s.sigma(t));
            assert!((a * a + g * g - 1.0).abs() < 1e-12, "alpha^2 + sigma^2 = 1 at t = {t}");
        }
    }

    #[test]
    fn cosine_schedule_is_clamped_at_zero_snr_end() {
        let s = Schedule::Cosine;
        assert!(s.log_snr(0.0) > s.log_snr(0.5) && s.log_snr(0.5) > s.log_snr(1.0));
        // cos(pi/2)^-2 - 1 is huge at t = 1; at t = 0 the 1e-5 clamp is not reached.
        assert!(s.log_snr(0.0) < -(1e-5f64).ln());
        assert!(s.log_snr(1.0).is_finite());
    }

    #[test]
    fn steps_match_the_update_formula() {
        let s = Schedule::Linear;
        let steps = s.steps(50);
        assert_eq!(steps.len(), 50);
        assert_eq!((steps[0].t, steps[49].t_next), (1.0, 0.0));
        assert_eq!(steps[49].noise_std, 0.0);
        // Recompute one step from the formula of docs/spec-notes.md section 6 with independent arithmetic.
        let st = steps[10];
        let (x, x0) = (0.37, -0.81);
        let c = 1.0 - (s.log_snr(st.t) - s.log_snr(st.t_next)).exp();
        assert!(c > 0.0 && c < 1.0);
        let mean = s.alpha(st.t_next) * (x * (1.0 - c) / s.alpha(st.t) + c * x0);
        assert!((st.x_coef * x + st.x0_coef * x0 - mean).abs() < 1e-12);
        let var = s.sigma(st.t_next).powi(2) * c;
        assert!((st.noise_std - var.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn parses_names() {
        assert_eq!("linear".parse::<Schedule>().unwrap(), Schedule::Linear);
        assert!("quadratic".parse::<Schedule>().unwrap_err().to_string().contains("quadratic"));
    }
}
