//! The brushes a comparison names: a kernel as `profile` spells it (`cusp_laplacian`), one of
//! the brush panel's presets (`Cusped Bi-Laplacian`, case and punctuation ignored), or a
//! custom blend `s=0.5,l=1.5` (sharpness, locality).

use kelvinlets::{BrushShape, Falloff, Kernel, Material, ParamError};

/// A named preset: (label, sharpness, locality, tri-scale).
pub const PRESETS: [(&str, f64, f64, bool); 6] = [
    ("Kelvinlet", 0.0, 0.0, false),
    ("Cusped", 1.0, 0.0, false),
    ("Laplacian", 0.0, 1.0, false),
    ("Bi-Laplacian", 0.0, 2.0, false),
    ("Cusped Bi-Laplacian", 1.0, 2.0, false),
    ("Tri-scale (2017)", 0.0, 0.0, true),
];

/// The six 3D kernels as the paper's Figure 11 compares them, in the kernels crate's order:
/// the smooth Kelvinlet, Laplacian and bi-Laplacian, then their cusped counterparts. (The
/// paper's text does not list the panels; this is smooth over cusped in Laplacian order.)
pub const FIGURE_11: [Kernel; 6] = Kernel::ALL;

/// A brush to compare: what the panel or legend calls it and its falloff.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedBrush {
    /// The label shown.
    pub label: String,
    /// The kernel blend.
    pub falloff: Falloff,
}

impl NamedBrush {
    /// The brush of one pure kernel.
    pub fn kernel(kernel: Kernel) -> Self {
        Self {
            label: kernel_label(kernel).to_string(),
            falloff: Falloff::Sharp {
                sharpness: if kernel.is_cusped() { 1.0 } else { 0.0 },
                locality: kernel.order() as f64,
            },
        }
    }

    /// The brush of preset `i` of [`PRESETS`].
    pub fn preset(i: usize) -> Option<Self> {
        let &(label, sharpness, locality, tri) = PRESETS.get(i)?;
        Some(Self {
            label: label.to_string(),
            falloff: if tri {
                Falloff::TriScale
            } else {
                Falloff::Sharp {
                    sharpness,
                    locality,
                }
            },
        })
    }

    /// The validated brush at scale `eps`.
    pub fn shape(&self, eps: f64, material: Material) -> Result<BrushShape, ParamError> {
        BrushShape::new(eps, material, self.falloff)
    }
}

/// The label of a pure kernel (the names of the paper's figures).
pub fn kernel_label(kernel: Kernel) -> &'static str {
    match kernel {
        Kernel::Kelvinlet => "Kelvinlet",
        Kernel::Laplacian => "Laplacian",
        Kernel::BiLaplacian => "Bi-Laplacian",
        Kernel::Cusp => "Cusped",
        Kernel::CuspLaplacian => "Cusped Laplacian",
        Kernel::CuspBiLaplacian => "Cusped Bi-Laplacian",
    }
}

/// Figure 11's six brushes.
pub fn figure_11() -> Vec<NamedBrush> {
    FIGURE_11.into_iter().map(NamedBrush::kernel).collect()
}

/// Lower case letters and digits only: `Tri-scale (2017)` → `triscale2017`.
fn squash(name: &str) -> String {
    name.chars()
        .filter(char::is_ascii_alphanumeric)
        .map(|c| c.to_ascii_lowercase())
        .collect()
}

/// One brush by name: a kernel of `profile`, a preset, or `s=…,l=…`.
pub fn parse_brush(name: &str) -> Result<NamedBrush, String> {
    let name = name.trim();
    if name.starts_with("s=") || name.starts_with("l=") {
        return parse_blend(name);
    }
    if let Some(kernel) = Kernel::from_name(name) {
        return Ok(NamedBrush::kernel(kernel));
    }
    let wanted = squash(name);
    let preset = PRESETS.iter().position(|&(label, ..)| {
        let label = squash(label);
        // `triscale` for `Tri-scale (2017)`
        label == wanted || label.trim_end_matches(char::is_numeric) == wanted
    });
    if let Some(brush) = preset.and_then(NamedBrush::preset) {
        return Ok(brush);
    }
    let kernels: Vec<&str> = Kernel::ALL.iter().map(|k| k.name()).collect();
    let presets: Vec<&str> = PRESETS.iter().map(|p| p.0).collect();
    Err(format!(
        "unknown brush '{name}' (expected a kernel: {}; a preset: {}; or s=SHARPNESS,l=LOCALITY)",
        kernels.join(", "),
        presets.join(", ")
    ))
}

/// `s=0.5,l=1.5` (either may be left out: sharpness 0, locality 1, as the brush's defaults).
fn parse_blend(text: &str) -> Result<NamedBrush, String> {
    let (mut sharpness, mut locality) = (None, None);
    for part in text.split(',') {
        let (key, value) = part
            .trim()
            .split_once('=')
            .ok_or_else(|| format!("'{part}' in '{text}' should be s=… or l=…"))?;
        let number = value
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("'{value}' in '{text}' is not a finite number"))?;
        let slot = match key.trim() {
            "s" => &mut sharpness,
            "l" => &mut locality,
            other => return Err(format!("'{other}=' in '{text}': expected s= or l=")),
        };
        if slot.replace(number).is_some() {
            return Err(format!("'{text}' gives {key}= twice"));
        }
    }
    let (s, l) = (sharpness.unwrap_or(0.0), locality.unwrap_or(1.0));
    if !(0.0..=1.0).contains(&s) {
        return Err(format!("sharpness s={s} is outside [0, 1]"));
    }
    if !(0.0..=2.0).contains(&l) {
        return Err(format!("locality l={l} is outside [0, 2]"));
    }
    Ok(NamedBrush {
        label: format!("s={s}, l={l}"),
        falloff: Falloff::Sharp {
            sharpness: s,
            locality: l,
        },
    })
}

/// A comma-separated list of brushes; a blend's `s=…,l=…` stays one brush
/// (`cusp,s=0.5,l=1,laplacian` is three).
pub fn parse_list(list: &str) -> Result<Vec<NamedBrush>, String> {
    let mut items: Vec<String> = Vec::new();
    for part in list.split(',') {
        let part = part.trim();
        let key = |p: &str| p.split_once('=').map(|(k, _)| k.trim().to_string());
        // `l=` right after an `s=` (or the other way round) belongs to the same blend
        if let (Some(k), Some(last)) = (key(part), items.last_mut()) {
            let last_keys: Vec<String> = last.split(',').filter_map(key).collect();
            if !last_keys.is_empty() && !last_keys.contains(&k) {
                last.push(',');
                last.push_str(part);
                continue;
            }
        }
        items.push(part.to_string());
    }
    if items.iter().all(String::is_empty) {
        return Err("the list of brushes is empty".into());
    }
    items.iter().map(|item| parse_brush(item)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_presets_and_blends_parse() {
        let b = parse_brush("cusp_laplacian").unwrap();
        assert_eq!(b.label, "Cusped Laplacian");
        assert_eq!(
            b.falloff,
            Falloff::Sharp {
                sharpness: 1.0,
                locality: 1.0
            }
        );
        assert_eq!(
            parse_brush("Cusped Bi-Laplacian").unwrap().label,
            "Cusped Bi-Laplacian"
        );
        assert_eq!(
            parse_brush("cusped-bilaplacian").unwrap().label,
            "Cusped Bi-Laplacian"
        );
        assert_eq!(parse_brush("triscale").unwrap().falloff, Falloff::TriScale);
        assert_eq!(
            parse_brush("Tri-scale (2017)").unwrap().falloff,
            Falloff::TriScale
        );
        let blend = parse_brush("s=0.25,l=1.5").unwrap();
        assert_eq!(
            blend.falloff,
            Falloff::Sharp {
                sharpness: 0.25,
                locality: 1.5
            }
        );
        assert_eq!(blend.label, "s=0.25, l=1.5");
        assert_eq!(
            parse_brush("l=2").unwrap().falloff,
            Falloff::Sharp {
                sharpness: 0.0,
                locality: 2.0
            }
        );
    }

    #[test]
    fn junk_is_refused_with_the_names_that_would_work() {
        let err = parse_brush("gaussian").unwrap_err();
        assert!(
            err.contains("cusp_bilaplacian") && err.contains("Tri-scale"),
            "{err}"
        );
        assert!(parse_brush("s=2,l=1").is_err());
        assert!(parse_brush("s=0,l=3").is_err());
        assert!(parse_brush("s=0,s=1").is_err());
        assert!(parse_brush("s=nan").is_err());
        assert!(parse_brush("x=1").is_err());
        assert!(parse_list("").is_err());
        assert!(parse_list("kelvinlet,,cusp").is_err());
    }

    #[test]
    fn a_list_keeps_each_blend_whole() {
        let list = parse_list("cusp, s=0.5,l=1, laplacian,l=2,s=1,s=0.1").unwrap();
        let labels: Vec<&str> = list.iter().map(|b| b.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "Cusped",
                "s=0.5, l=1",
                "Laplacian",
                "s=1, l=2",
                "s=0.1, l=1"
            ]
        );
    }

    #[test]
    fn figure_11_has_every_kernel_once_smooth_first() {
        let brushes = figure_11();
        assert_eq!(brushes.len(), 6);
        let cusped: Vec<bool> = brushes
            .iter()
            .map(|b| matches!(b.falloff, Falloff::Sharp { sharpness, .. } if sharpness == 1.0))
            .collect();
        assert_eq!(cusped, [false, false, false, true, true, true]);
        for kernel in Kernel::ALL {
            assert_eq!(
                parse_brush(kernel.name()).unwrap(),
                NamedBrush::kernel(kernel)
            );
        }
    }
}
