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

/// An RGB raster frame in the look of mpe2's pygame renderer (`render_mode="rgb_array"`):
/// a white background, every visible entity in world order (agents, then landmarks) as a
/// disc of its colour × 200 with a one-pixel black rim, the camera fitted to the entity
/// farthest from the origin, y pointing up, and (mpe2's `dynamic_rescaling`) radii scaled by
/// 0.9 × `original_cam_range` / the current range, where `original_cam_range` is the range
/// at the episode's reset. Discs are rasterised with pygame's integer midpoint circle (centre
/// and radius truncated to integers, a disc of radius r spanning c − r … c + r − 1). mpe2's
/// "agent sends word" captions are not drawn (no font rasteriser here).
///
/// `visible_landmarks` hides landmarks (collect_treasure's picked-up treasures); `None`
/// shows all. `original_cam_range = None` turns the rescaling off (radius = size × 350). Returns `width × height × 3` bytes, row-major from the top-left corner.
pub fn render_rgb(
    world: &World,
    state: &WorldState,
    visible_landmarks: Option<&[bool]>,
    original_cam_range: Option<f64>,
    width: u32,
    height: u32,
) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    let mut frame = vec![255u8; w * h * 3];
    let shown = |j: usize| visible_landmarks.is_none_or(|v| v.get(j).copied().unwrap_or(true));
    let mut entities: Vec<([f64; 2], f64, [f64; 3])> = Vec::new();
    for (body, st) in world.agents.iter().zip(&state.agents) {
        entities.push((st.p_pos, body.size, body.color));
    }
    for (j, (body, st)) in world.landmarks.iter().zip(&state.landmarks).enumerate() {
        if shown(j) {
            entities.push((st.p_pos, body.size, body.color));
        }
    }
    let cam_range = camera_range(entities.iter().map(|e| e.0));
    let scaling = original_cam_range.map_or(1.0, |o| 0.9 * o / cam_range);
    let half_w = f64::from(width / 2);
    let half_h = f64::from(height / 2);
    for (p, size, color) in entities {
        // mpe2: x = (x / cam) * width // 2 * 0.9 + width // 2 (floor division of the float)
        let x = ((p[0] / cam_range) * f64::from(width) / 2.0).floor() * 0.9 + half_w;
        let y = ((-p[1] / cam_range) * f64::from(height) / 2.0).floor() * 0.9 + half_h;
        let radius = size * 350.0 * scaling;
        let fill = color.map(|c| (c * 200.0).clamp(0.0, 255.0) as u8);
        let (cx, cy, r) = (x as i64, y as i64, radius as i64);
        let mut put = |px: i64, py: i64, rgb: [u8; 3]| {
            if px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h {
                let at = (py as usize * w + px as usize) * 3;
                frame[at..at + 3].copy_from_slice(&rgb);
            }
        };
        midpoint_disc(cx, cy, r, |x0, x1, yy| {
            for xx in x0..=x1 {
                put(xx, yy, fill);
            }
        });
        midpoint_ring(cx, cy, r, |xx, yy| put(xx, yy, [0, 0, 0]));
    }
    frame
}

/// The largest |coordinate| of the given positions (1 if they are all at the origin).
pub fn camera_range(positions: impl Iterator<Item = [f64; 2]>) -> f64 {
    let m = positions.fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs()));
    if m > 0.0 { m } else { 1.0 }
}

/// Walk pygame's integer midpoint circle of `radius`: one call per step with the octant
/// point `(x, y)` and whether the decision variable is non-negative after the step.
fn midpoint_steps(radius: i64, mut step: impl FnMut(i64, i64, bool)) {
    let (mut f, mut dd_x, mut dd_y, mut x, mut y) = (1 - radius, 0, -2 * radius, 0, radius);
    while x < y {
        if f >= 0 {
            y -= 1;
            dd_y += 2;
            f += dd_y;
        }
        x += 1;
        dd_x += 2;
        f += dd_x + 1;
        step(x, y, f >= 0);
    }
}

/// Horizontal spans `(x0, x1, y)` of a filled disc (pygame's filled circle: a row is drawn
/// only where the outer octant is about to step in).
fn midpoint_disc(x0: i64, y0: i64, radius: i64, mut span: impl FnMut(i64, i64, i64)) {
    midpoint_steps(radius, |x, y, stepping| {
        if stepping {
            span(x0 - x, x0 + x - 1, y0 + y - 1);
            span(x0 - x, x0 + x - 1, y0 - y);
        }
        span(x0 - y, x0 + y - 1, y0 + x - 1);
        span(x0 - y, x0 + y - 1, y0 - x);
    });
}

/// The pixels of a one-pixel circle (pygame's thin circle: the eight octant points).
fn midpoint_ring(x0: i64, y0: i64, radius: i64, mut dot: impl FnMut(i64, i64)) {
    midpoint_steps(radius, |x, y, _| {
        for (px, py) in [
            (x0 + x - 1, y0 + y - 1),
            (x0 - x, y0 + y - 1),
            (x0 + x - 1, y0 - y),
            (x0 - x, y0 - y),
            (x0 + y - 1, y0 + x - 1),
            (x0 + y - 1, y0 - x),
            (x0 - y, y0 + x - 1),
            (x0 - y, y0 - x),
        ] {
            dot(px, py);
        }
    });
}

/// Encode RGB frames (`width × height × 3` bytes each, as [`render_rgb`] draws them) as an
/// animated, looping GIF at `fps` frames per second. Frames with at most 256 colours in all
/// (every MPE frame: white, black and the entity colours) use one exact global palette;
/// otherwise each frame is quantised (NeuQuant).
pub fn encode_gif(frames: &[Vec<u8>], width: u16, height: u16, fps: u16) -> Result<Vec<u8>, String> {
    let n = usize::from(width) * usize::from(height) * 3;
    if let Some(k) = frames.iter().position(|f| f.len() != n) {
        return Err(format!("frame {k} has {} bytes, expected {width} × {height} × 3 = {n}", frames[k].len()));
    }
    let mut palette: Vec<[u8; 3]> = Vec::new();
    let mut exact = true;
    'scan: for f in frames {
        for px in f.chunks_exact(3) {
            let c = [px[0], px[1], px[2]];
            if !palette.contains(&c) {
                if palette.len() == 256 {
                    exact = false;
                    break 'scan;
                }
                palette.push(c);
            }
        }
    }
    let delay = (100 / fps.max(1)).max(1);
    let mut out = Vec::new();
    {
        let global: Vec<u8> = if exact { palette.iter().flatten().copied().collect() } else { Vec::new() };
        let mut encoder = gif::Encoder::new(&mut out, width, height, &global).map_err(|e| e.to_string())?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(|e| e.to_string())?;
        for f in frames {
            let mut frame = if exact {
                let indices: Vec<u8> = f
                    .chunks_exact(3)
                    .map(|px| palette.iter().position(|c| c == &[px[0], px[1], px[2]]).unwrap_or(0) as u8)
                    .collect();
                gif::Frame::from_indexed_pixels(width, height, indices, None)
            } else {
                gif::Frame::from_rgb_speed(width, height, f, 10)
            };
            frame.delay = delay;
            encoder.write_frame(&frame).map_err(|e| e.to_string())?;
        }
    }
    Ok(out)
}
