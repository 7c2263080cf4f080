//! What `lagvae eval` reports (RUN/eval.json), and its Markdown rendering.
use crate::model::integrate::Integrator;
use crate::system::CoordKind;

/// What `lagvae eval` writes to RUN/eval.json.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EvalReport {
    /// System.
    pub system: String,
    /// Checkpoint evaluated.
    pub checkpoint: String,
    /// Integrator of the rollouts.
    pub integrator: Integrator,
    /// Frames per window (T_pred + 1).
    pub window: usize,
    /// Per-pixel MSE over the training windows whose rollout did not
    /// diverge (all of them unless `diverged` says otherwise; NaN if none).
    #[serde(deserialize_with = "nan_if_null")]
    pub train_mse: f64,
    /// Per-pixel MSE over the test windows whose rollout did not diverge.
    #[serde(deserialize_with = "nan_if_null")]
    pub test_mse: f64,
    /// Windows evaluated (train, test).
    pub windows: (usize, usize),
    /// Of those, the windows whose rollout diverged (train, test): a
    /// non-finite error, or more than 1 a pixel in some frame and channel
    /// ([`add_windows_unless_diverged`]). The MSEs leave them out. An
    /// eval.json from before this field counted every window in.
    #[serde(default)]
    pub diverged: (usize, usize),
    /// Where the test error is: by frame of the window and by colour channel.
    #[serde(default)]
    pub test_breakdown: Option<MseBreakdown>,
    /// Learned-vs-true coordinates after the fit, one per coordinate; for a
    /// Cartesian latent (PAIG) x and y of each object against where it is
    /// drawn ([`fit_cartesian`]).
    pub coordinates: Vec<CoordFit>,
    /// Pearson correlation of the learned V with the true potential at the
    /// test frames' true configurations (mapped through the fits); None for
    /// MLP dynamics, which have no V, and for a Cartesian latent.
    pub potential_corr: Option<f64>,
    /// The least-squares scale of the learned V against the true one (V
    /// learned ~ scale * V true + offset): M, V and g are learned up to one
    /// common factor, and this is it; the controller's gains act divided by
    /// it. None where `potential_corr` is.
    #[serde(default)]
    pub potential_scale: Option<f64>,
    /// The learned link length in metres, for systems with one.
    pub link_length_m: Option<f64>,
    /// The learned forced response M^-1 g against the true one at the
    /// control goal (None where `potential_corr` is).
    #[serde(default)]
    pub input_response: Option<InputResponse>,
    /// What two models that learned nothing score on the same windows (None
    /// in an eval.json from before this field).
    #[serde(default)]
    pub reference: Option<ReferenceMse>,
    /// Valid prediction time and the error of long rollouts (None in an
    /// eval.json from before this field).
    #[serde(default)]
    pub horizon: Option<super::horizon::HorizonReport>,
    /// The same rollouts started from the true coordinates of the first two
    /// frames (`lagvae eval --true-start`); None without the flag.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_true_start: Option<super::horizon::HorizonReport>,
}

/// Per-pixel MSE, over the same windows and with the same normalisation as
/// the learned model's, of two predictions that learned nothing: the scale
/// a failed variant is measured against.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReferenceMse {
    /// Every frame black (draws nothing): (train, test).
    pub black: (f64, f64),
    /// Every frame the pixel-wise mean of all training frames: (train, test).
    pub mean_frame: (f64, f64),
}

impl EvalReport {
    /// A line saying how many windows' rollouts diverged, if any did.
    pub fn diverged_note(&self) -> Option<String> {
        let ((dt, ds), (nt, ns)) = (self.diverged, self.windows);
        (dt + ds > 0).then(|| {
            format!(
                "the {} rollout diverged (a non-finite error, or over 1 a pixel) on {dt} of {nt} train and {ds} of {ns} test windows, left out of the MSE",
                format!("{:?}", self.integrator).to_uppercase()
            )
        })
    }
    /// The report as the Markdown `lagvae eval` prints: the MSE table, then
    /// one line per finding (coordinate fits, V, the input response).
    pub fn to_markdown(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::new();
        macro_rules! line {
            ($o:expr, $($arg:tt)*) => {
                writeln!($o, $($arg)*).expect("writing to a String")
            };
        }
        line!(
            out,
            "| {} ({:?}, {} frames) | train | test |",
            self.system,
            self.integrator,
            self.window
        );
        line!(out, "|---|---|---|");
        line!(
            out,
            "| per-pixel MSE x 1e-3 | {:.3} | {:.3} |",
            self.train_mse * 1e3,
            self.test_mse * 1e3
        );
        if let Some(f) = &self.reference {
            line!(
                out,
                "| black frames (draws nothing) x 1e-3 | {:.3} | {:.3} |",
                f.black.0 * 1e3,
                f.black.1 * 1e3
            );
            line!(
                out,
                "| the mean training frame x 1e-3 | {:.3} | {:.3} |",
                f.mean_frame.0 * 1e3,
                f.mean_frame.1 * 1e3
            );
        }
        line!(out, "| windows | {} | {} |", self.windows.0, self.windows.1);
        if let Some(note) = self.diverged_note() {
            line!(out, "warning: {note}");
        }
        if let Some(b) = &self.test_breakdown {
            let fmt = |v: &[f64]| {
                v.iter()
                    .map(|x| format!("{:.3}", x * 1e3))
                    .collect::<Vec<_>>()
                    .join(" / ")
            };
            line!(
                out,
                "test per-pixel MSE x 1e-3 by frame (0 reconstructed, the rest rolled out): {}",
                fmt(&b.by_frame)
            );
            line!(
                out,
                "test per-pixel MSE x 1e-3 by channel (sums to the total): {}",
                fmt(&b.by_channel)
            );
        }
        for h in self.horizon.iter().chain(&self.horizon_true_start) {
            for line in h.to_markdown_lines() {
                line!(out, "{line}");
            }
        }
        for c in &self.coordinates {
            let unit = match c.kind {
                CoordKind::Angle => "rad",
                CoordKind::Position => "m",
            };
            line!(
                out,
                "{}: fit scale {:+.4}, offset {:.3} {unit}; test error median {:.4} {unit}, p90 {:.4} {unit}",
                c.name, c.scale, c.offset, c.median_error, c.p90_error
            );
            let bins: Vec<String> = c
                .by_range
                .iter()
                .map(|b| {
                    format!(
                        "[{:+.2}, {:+.2}) {:.3} (n={})",
                        b.from, b.to, b.median_error, b.frames
                    )
                })
                .collect();
            line!(
                out,
                "  median error by true {} range: {}",
                c.name,
                bins.join(", ")
            );
        }
        if let Some(l) = self.link_length_m {
            line!(out, "learned link length: {l:.3} m");
        }
        match self.potential_corr {
            Some(c) => line!(
                out,
                "corr(V learned, V true) = {c:.4}; V learned = {:.4} x V true + const (the learned energy scale; the control gains act divided by it)",
                self.potential_scale.unwrap_or(f64::NAN)
            ),
            None => line!(
                out,
                "no V compared (MLP dynamics have no V; PAIG's V is on Cartesian positions, not the true coordinates)"
            ),
        }
        if let Some(ir) = &self.input_response {
            let fmt = |a: &[Vec<f64>]| {
                a.iter()
                    .map(|row| {
                        row.iter()
                            .map(|x| format!("{x:+.3}"))
                            .collect::<Vec<_>>()
                            .join(" ")
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            };
            line!(
                out,
                "M^-1 g at the control goal q = {:?} (true coordinates): learned [{}], true [{}]",
                ir.at,
                fmt(&ir.learned),
                fmt(&ir.truth)
            );
            if let (Some(a), Some(b), Some(round)) =
                (ir.det_learned, ir.det_true, ir.turned_round())
            {
                let verdict = if round {
                    "OPPOSITE orientation: the controller's inverse of the learned g pushes the wrong way there"
                } else {
                    "same orientation"
                };
                line!(out, "  det learned {a:+.3}, true {b:+.3}: {verdict}");
            }
            if let Some(a) = ir.alignment {
                line!(
                    out,
                    "  alignment {a:+.3} (min over directions of what a commanded acceleration becomes along itself, per its size; 1 = the true response up to scale, <= 0 = some command lost or reversed)"
                );
            }
        }
        out
    }
}

/// How the configuration accelerates per unit of each input, M(q)^-1 g(q)
/// [n x m], learned and true, at one true configuration. M and g are learned
/// up to one common factor, which cancels here, so the two compare directly
/// once the learned rows are mapped to true coordinates through the fits.
/// The energy-based controller inverts the learned g at the goal: where the
/// learned response turns the plane the other way (determinants of opposite
/// sign), its controls push the wrong way and no gains help.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputResponse {
    /// The true configuration q (the control goal).
    pub at: Vec<f64>,
    /// Learned M^-1 g, rows in true coordinates (joint angles, metres).
    pub learned: Vec<Vec<f64>>,
    /// True M^-1 g.
    pub truth: Vec<Vec<f64>>,
    /// det of the learned response (square systems).
    pub det_learned: Option<f64>,
    /// det of the true response (square systems).
    pub det_true: Option<f64>,
    /// How well the learned response stands in for the true one in the
    /// controller: min over unit x of x . P x / |P| with P = true times
    /// learned^-1, what a commanded acceleration becomes (1 at best, <= 0
    /// when some command is lost or reversed; square systems; absent from
    /// reports written before it).
    #[serde(default)]
    pub alignment: Option<f64>,
}

impl InputResponse {
    /// Whether the learned response turns the plane the other way round from
    /// the true one (determinants of opposite sign, or a singular learned
    /// one); None where the response is not square.
    pub fn turned_round(&self) -> Option<bool> {
        Some(self.det_learned? * self.det_true? <= 0.0)
    }
}

/// One per-pixel MSE split two ways, so a reader sees whether the error is in
/// the reconstructed frame 0 or the rolled-out ones, and in which object's
/// channel.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MseBreakdown {
    /// Per-pixel MSE of each frame of the window (their mean is the total).
    #[serde(deserialize_with = "nans_if_null")]
    pub by_frame: Vec<f64>,
    /// Each channel's share of the total per-pixel MSE (their sum is the
    /// total); with one object per channel, the error of each object.
    #[serde(deserialize_with = "nans_if_null")]
    pub by_channel: Vec<f64>,
}

impl MseBreakdown {
    /// The total per-pixel MSE it splits.
    pub fn total(&self) -> f64 {
        self.by_channel.iter().sum()
    }
}

/// JSON has no NaN (serde_json writes null): read null back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The same for a list of numbers.
fn nans_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec<f64>, D::Error> {
    let v = <Vec<Option<f64>> as serde::Deserialize>::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

/// The fit of one true coordinate from its learned one (on train) and its
/// errors (on test): true = sign * learned + offset for an angle (circular
/// errors), true = scale * learned + offset for a position.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CoordFit {
    /// Coordinate name; `abs` marks an absolute angle (a link hanging from
    /// another, compared with the sum of the true angles up the chain).
    pub name: String,
    /// Angle or position.
    pub kind: CoordKind,
    /// +-1 for an angle, the least-squares scale for a position.
    pub scale: f64,
    /// Radians or metres.
    pub offset: f64,
    /// Median error on test frames (radians, or metres).
    pub median_error: f64,
    /// 90th percentile of the error on test frames.
    pub p90_error: f64,
    /// The test errors by range of the true value: a model that encodes
    /// part of the range wrongly (a saturated encoder, a flipped half) shows
    /// here even when the overall median looks fine.
    #[serde(default)]
    pub by_range: Vec<ErrorBin>,
}

/// Test errors of the frames whose true coordinate lies in `[from, to)`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorBin {
    /// Lower edge (radians, or metres).
    pub from: f64,
    /// Upper edge.
    pub to: f64,
    /// Test frames in the range.
    pub frames: usize,
    /// Median error of those frames (NaN-free: 0 frames give 0).
    pub median_error: f64,
}

impl CoordFit {
    /// The map true = scale * learned + offset alone, no errors measured (a
    /// map known in advance, as in tests).
    pub fn exact(name: &str, kind: CoordKind, scale: f64, offset: f64) -> Self {
        Self {
            name: name.into(),
            kind,
            scale,
            offset,
            median_error: 0.0,
            p90_error: 0.0,
            by_range: Vec::new(),
        }
    }

    /// The true coordinate predicted from a learned one.
    pub fn apply(&self, learned: f64) -> f64 {
        self.scale * learned + self.offset
    }

    /// The learned coordinate that maps to `truth`.
    pub fn invert(&self, truth: f64) -> f64 {
        (truth - self.offset) / self.scale
    }
}
