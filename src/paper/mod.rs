//! The paper's numbers and names that the harness reports against
//! (docs/paper.md).
use crate::system::SystemKind;

pub mod figures;

/// The ablation variants, in the table's order, with the paper's names.
pub const VARIANTS: [(&str, &str); 8] = [
    ("cavae", "Lagrangian + caVAE"),
    ("mlp_dynamics", "MLP dynamics + caVAE"),
    ("caae", "Lagrangian + caAE"),
    ("trad_encoder", "tradEncoder + caDecoder"),
    ("trad_decoder", "caEncoder + tradDecoder"),
    ("plain_vae", "Lagrangian + plain VAE"),
    ("paig", "PAIG"),
    ("hgn", "HGN"),
];

/// The paper's train / test per-pixel MSE x 1e-3 (docs/paper.md).
pub fn paper_mse(system: SystemKind, variant: &str) -> Option<&'static str> {
    if !system.is_paper() {
        return None;
    }
    Some(match (variant, system.name()) {
        ("cavae", "pendulum") => "1.834 / 1.867",
        ("cavae", "cartpole") => "3.478 / 3.593",
        ("cavae", "acrobot") => "2.589 / 2.741",
        ("mlp_dynamics", "pendulum") => "1.826 / 1.863",
        ("mlp_dynamics", "cartpole") => "13.92 / 15.02",
        ("mlp_dynamics", "acrobot") => "2.580 / 2.955",
        ("caae", "pendulum") => "1.860 / 1.896",
        ("caae", "cartpole") => "4.153 / 4.238",
        ("caae", "acrobot") => "9.502 / 9.587",
        ("trad_encoder", "cartpole") => "18.48 / 19.14",
        ("trad_encoder", "acrobot") => "4.223 / 5.026",
        ("plain_vae", "pendulum") => "2.404 / 2.520",
        ("plain_vae", "cartpole") | ("plain_vae", "acrobot") => "diverged",
        // HGN: test only, from the reference implementation's analysis.
        ("hgn", "pendulum") => "- / 0.71",
        ("hgn", "cartpole") => "- / 2.9",
        ("hgn", "acrobot") => "- / 2.67",
        _ => return None,
    })
}
