//! SVG rendering of a world state or an episode (no window, no system libraries).
//!
//! Agents and landmarks are circles with their true radii, coloured by role (predators red,
//! prey / cooperative agents their scenario colour, landmarks grey), like the paper's Fig. 2.
//! The view is the square [−extent, extent]² with y pointing up.

use std::fmt::Write;

use crate::world::{World, WorldState};

/// Rendering options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Image width and height in pixels.
    pub pixels: u32,
    /// Half-width of the shown square in world units.
    pub extent: f64,
    /// Draw the arena boundary |x|, |y| = 1.
    pub arena: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { pixels: 480, extent: 1.3, arena: true }
    }
}

fn rgb(c: [f64; 3]) -> String {
    let to = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    format!("#{:02x}{:02x}{:02x}", to(c[0]), to(c[1]), to(c[2]))
}

/// Render one state of `world`'s bodies as an SVG document. `trail` (earlier states of the
/// same episode) is drawn as faded polylines behind the agents.
pub fn render_svg(
    world: &World,
    state: &WorldState,
    trail: &[WorldState],
    caption: Option<&str>,
    opts: RenderOptions,
) -> String {
    let px = f64::from(opts.pixels);
    let scale = px / (2.0 * opts.extent);
    let sx = |x: f64| (x + opts.extent) * scale;
    let sy = |y: f64| (opts.extent - y) * scale;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{p}" height="{p}" viewBox="0 0 {p} {p}">"#,
        p = opts.pixels
    );
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#ffffff"/>"##);
    if opts.arena {
        let _ = writeln!(
            s,
            r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="none" stroke="#999999" stroke-dasharray="4 4"/>"##,
            sx(-1.0),
            sy(1.0),
            2.0 * scale,
            2.0 * scale
        );
    }
    for (j, body) in world.landmarks.iter().enumerate() {
        let p = state.landmarks[j].p_pos;
        let _ = writeln!(
            s,
            r#"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="{}" fill-opacity="0.8"><title>{}</title></circle>"#,
            sx(p[0]),
            sy(p[1]),
            body.size * scale,
            rgb(body.color),
            body.name
        );
    }
    for (i, body) in world.agents.iter().enumerate() {
        if !trail.is_empty() {
            let pts: Vec<String> = trail
                .iter()
                .chain(std::iter::once(state))
                .map(|st| format!("{:.2},{:.2}", sx(st.agents[i].p_pos[0]), sy(st.agents[i].p_pos[1])))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-opacity="0.4" stroke-width="2"/>"#,
                pts.join(" "),
                rgb(body.color)
            );
        }
        let p = state.agents[i].p_pos;
        let _ = writeln!(
            s,
            r##"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="{}" stroke="#333333"><title>{}</title></circle>"##,
            sx(p[0]),
            sy(p[1]),
            body.size * scale,
            rgb(body.color),
            body.name
        );
    }
    if let Some(text) = caption {
        let escaped = text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
        let _ = writeln!(
            s,
            r##"<text x="8" y="20" font-family="sans-serif" font-size="14" fill="#222222">{escaped}</text>"##
        );
    }
    s.push_str("</svg>\n");
    s
}

/// One SVG per state of an episode, each with the trail so far and a "step k" caption.
pub fn render_episode(world: &World, states: &[WorldState], opts: RenderOptions) -> Vec<String> {
    (0..states.len()).map(|k| render_svg(world, &states[k], &states[..k], Some(&format!("step {k}")), opts)).collect()
}
