//! The viewport's heat map colours on the CPU, for what is drawn beside the mesh (the
//! `figure` command's colour bar): the same stops and fade as `heat_ramp` and `fs_heat` in
//! `shader.wgsl` (a test holds the two together).

/// The ramp's stops, linear RGB: dark blue, blue, green, yellow, red.
pub const HEAT_STOPS: [[f32; 3]; 5] = [
    [0.02, 0.05, 0.45],
    [0.0, 0.45, 0.8],
    [0.1, 0.7, 0.2],
    [0.95, 0.8, 0.05],
    [0.85, 0.08, 0.03],
];

/// Over this fraction of the scale the heat fades in from the surface's own colour.
pub const FADE_IN: f32 = 0.08;

/// `heat_ramp(t)` of the shader, linear RGB, t clamped to [0, 1].
pub fn heat_ramp(t: f32) -> [f32; 3] {
    let x = t.clamp(0.0, 1.0) * 4.0;
    let i = (x as usize).min(3);
    let f = x - i as f32;
    let (a, b) = (HEAT_STOPS[i], HEAT_STOPS[i + 1]);
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * f)
}

/// The albedo `fs_heat` gives a surface of colour `base` (linear) at heat `t`.
pub fn heat_albedo(t: f32, base: [f32; 3]) -> [f32; 3] {
    let s = (t / FADE_IN).clamp(0.0, 1.0);
    let fade = s * s * (3.0 - 2.0 * s);
    let ramp = heat_ramp(t);
    std::array::from_fn(|k| base[k] + (ramp[k] - base[k]) * fade)
}

/// Linear → sRGB-encoded byte.
pub fn srgb_byte(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let e = if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (e * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stops_and_fade_are_the_shaders() {
        let shader = crate::render::SHADER;
        for [r, g, b] in HEAT_STOPS {
            let literal = format!("vec3<f32>({r:?}, {g:?}, {b:?})");
            assert!(shader.contains(&literal), "{literal} is not in shader.wgsl");
        }
        assert!(shader.contains("smoothstep(0.0, 0.08, in.heat)"));
        assert!(shader.contains("clamp(t, 0.0, 1.0) * 4.0"));
    }

    #[test]
    fn the_ramp_runs_blue_to_red_through_its_stops() {
        let close = |a: [f32; 3], b: [f32; 3]| (0..3).all(|k| (a[k] - b[k]).abs() < 1e-6);
        assert!(close(heat_ramp(0.0), HEAT_STOPS[0]));
        assert!(close(heat_ramp(0.5), HEAT_STOPS[2]));
        assert!(close(heat_ramp(1.0), HEAT_STOPS[4]));
        assert!(close(heat_ramp(7.0), HEAT_STOPS[4]));
        let mid = heat_ramp(0.125);
        assert!((mid[2] - 0.625).abs() < 1e-6);
        let base = [0.5, 0.5, 0.5];
        assert_eq!(heat_albedo(0.0, base), base);
        assert!(close(heat_albedo(0.5, base), HEAT_STOPS[2]));
        assert_eq!(srgb_byte(1.0), 255);
        assert_eq!(srgb_byte(0.0), 0);
        assert_eq!(srgb_byte(0.215_861), 128);
    }
}
