//! The eye-in-hand camera: renders what it sees down the tool axis with tiny-skia
//! (anti-aliased paths under a world-to-pixel transform), then applies the sensor's
//! exposure, contrast and noise. The state reaches the image only through geometry:
//! where the bolt and the block are relative to the tool.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use tiny_skia::{
    Color, FillRule, GradientStop, LinearGradient, Paint, PathBuilder, Pixmap, Point,
    RadialGradient, Shader, SpreadMode, Stroke, Transform,
};

use crate::SimError;
use crate::params::CameraParams;
use crate::scenario::Scene;
use crate::world::{Vec2, World};

/// An 8-bit RGB image, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height * 3` bytes, row-major, RGB.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// The image as a `sensor_msgs/msg/Image` (rgb8) with `header`.
    pub fn to_image_msg(&self, header: unbolt_schemas::HeaderMsg) -> unbolt_schemas::ImageMsg {
        unbolt_schemas::ImageMsg {
            header,
            height: self.height,
            width: self.width,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: self.width * 3,
            data: self.data.clone(),
        }
    }

    /// The image as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, SimError> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .map_err(|e| SimError::Png(e.to_string()))?;
        writer
            .write_image_data(&self.data)
            .map_err(|e| SimError::Png(e.to_string()))?;
        writer.finish().map_err(|e| SimError::Png(e.to_string()))?;
        Ok(out)
    }
}

fn rgba(rgb: [f64; 3], alpha: f64) -> Color {
    let c = |v: f64| (v.clamp(0.0, 255.0) / 255.0) as f32;
    Color::from_rgba(
        c(rgb[0]),
        c(rgb[1]),
        c(rgb[2]),
        alpha.clamp(0.0, 1.0) as f32,
    )
    .unwrap_or(Color::BLACK)
}

fn paint_solid(rgb: [f64; 3], alpha: f64) -> Paint<'static> {
    Paint {
        shader: Shader::SolidColor(rgba(rgb, alpha)),
        anti_alias: true,
        ..Paint::default()
    }
}

fn pt(p: Vec2) -> Point {
    Point::from_xy(p[0] as f32, p[1] as f32)
}

fn grey(level: f64) -> [f64; 3] {
    [level, level, level]
}

/// A regular hexagon path (circumradius `r`), in millimetres.
fn hexagon(center: Vec2, r: f64, yaw: f64) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    for k in 0..6 {
        let a = yaw + f64::from(k) * std::f64::consts::FRAC_PI_3;
        let p = pt([center[0] + r * a.cos(), center[1] + r * a.sin()]);
        if k == 0 {
            pb.move_to(p.x, p.y)
        } else {
            pb.line_to(p.x, p.y)
        }
    }
    pb.close();
    pb.finish()
}

/// Draws one bolt: washer, hex head with a lit and a shaded side, chamfer ring.
fn draw_bolt(
    pixmap: &mut Pixmap,
    t: Transform,
    center: Vec2,
    yaw: f64,
    scene: &Scene,
    across_flats_mm: f64,
    washer_d_mm: f64,
) {
    let light = [scene.light_angle_rad.cos(), scene.light_angle_rad.sin()];
    draw_washer(pixmap, t, center, light, washer_d_mm / 2.0);
    draw_hex_head(pixmap, t, center, yaw, light, across_flats_mm);
}

/// The washer with its shadow on the cover, lit from `light`.
fn draw_washer(pixmap: &mut Pixmap, t: Transform, center: Vec2, light: Vec2, washer_r: f64) {
    let Some(washer) =
        PathBuilder::from_circle(center[0] as f32, center[1] as f32, washer_r as f32)
    else {
        return;
    };
    // Shadow of the washer on the cover, away from the light.
    let shadow_t = t.pre_translate(-(light[0] * 0.8) as f32, -(light[1] * 0.8) as f32);
    pixmap.fill_path(
        &washer,
        &paint_solid(grey(20.0), 0.35),
        FillRule::Winding,
        shadow_t,
        None,
    );
    let mut paint = paint_solid(grey(190.0), 1.0);
    if let Some(shader) = RadialGradient::new(
        pt([
            center[0] + light[0] * washer_r * 0.4,
            center[1] + light[1] * washer_r * 0.4,
        ]),
        pt(center),
        washer_r as f32 * 1.3,
        vec![
            GradientStop::new(0.0, rgba(grey(215.0), 1.0)),
            GradientStop::new(1.0, rgba(grey(120.0), 1.0)),
        ],
        SpreadMode::Pad,
        Transform::identity(),
    ) {
        paint.shader = shader;
    }
    pixmap.fill_path(&washer, &paint, FillRule::Winding, t, None);
    pixmap.stroke_path(
        &washer,
        &paint_solid(grey(70.0), 0.9),
        &stroke(0.35),
        t,
        None,
    );
}

/// The hex head with a lit and a shaded side, and the chamfer ring.
fn draw_hex_head(
    pixmap: &mut Pixmap,
    t: Transform,
    center: Vec2,
    yaw: f64,
    light: Vec2,
    across_flats_mm: f64,
) {
    let hex_r = across_flats_mm / 3f64.sqrt();
    if let Some(hex) = hexagon(center, hex_r, yaw) {
        let mut paint = paint_solid(grey(110.0), 1.0);
        if let Some(shader) = LinearGradient::new(
            pt([center[0] + light[0] * hex_r, center[1] + light[1] * hex_r]),
            pt([center[0] - light[0] * hex_r, center[1] - light[1] * hex_r]),
            vec![
                GradientStop::new(0.0, rgba(grey(175.0), 1.0)),
                GradientStop::new(1.0, rgba(grey(55.0), 1.0)),
            ],
            SpreadMode::Pad,
            Transform::identity(),
        ) {
            paint.shader = shader;
        }
        pixmap.fill_path(&hex, &paint, FillRule::Winding, t, None);
        pixmap.stroke_path(&hex, &paint_solid(grey(30.0), 0.95), &stroke(0.45), t, None);
    }
    if let Some(chamfer) = PathBuilder::from_circle(
        center[0] as f32,
        center[1] as f32,
        (across_flats_mm * 0.42) as f32,
    ) {
        pixmap.stroke_path(
            &chamfer,
            &paint_solid(grey(200.0), 0.6),
            &stroke(0.3),
            t,
            None,
        );
    }
}

/// A plain stroke of `width` (mm).
fn stroke(width: f32) -> Stroke {
    Stroke {
        width,
        ..Stroke::default()
    }
}

/// Draws the wood block with a drop shadow and grain along its length.
fn draw_block(pixmap: &mut Pixmap, t: Transform, block: &crate::world::Obstacle, scene: &Scene) {
    let corners = block.corners();
    let mut pb = PathBuilder::new();
    pb.move_to(corners[0][0] as f32, corners[0][1] as f32);
    for c in &corners[1..] {
        pb.line_to(c[0] as f32, c[1] as f32);
    }
    pb.close();
    let Some(path) = pb.finish() else { return };
    let light = [scene.light_angle_rad.cos(), scene.light_angle_rad.sin()];
    let shadow_t = t.pre_translate(-(light[0] * 1.6) as f32, -(light[1] * 1.6) as f32);
    pixmap.fill_path(
        &path,
        &paint_solid(grey(15.0), 0.45),
        FillRule::Winding,
        shadow_t,
        None,
    );
    pixmap.fill_path(
        &path,
        &paint_solid(scene.wood_rgb, 1.0),
        FillRule::Winding,
        t,
        None,
    );

    // Grain: gently waving lines along the block's length, in its own frame.
    let (s, c) = block.yaw_rad.sin_cos();
    let to_world = |x: f64, y: f64| {
        [
            block.center_mm[0] + c * x - s * y,
            block.center_mm[1] + s * x + c * y,
        ]
    };
    let (hl, hw) = (block.length_mm / 2.0, block.width_mm / 2.0);
    let dark = [
        scene.wood_rgb[0] * 0.62,
        scene.wood_rgb[1] * 0.55,
        scene.wood_rgb[2] * 0.5,
    ];
    let n = scene.grain_phases.len().max(1);
    for (i, phase) in scene.grain_phases.iter().enumerate() {
        let y0 = -hw + block.width_mm * (i as f64 + 0.5) / n as f64;
        let mut pb = PathBuilder::new();
        let steps = 12;
        for k in 0..=steps {
            let x = -hl + block.length_mm * f64::from(k) / f64::from(steps);
            let y = (y0 + 0.6 * (x * 0.35 + phase).sin()).clamp(-hw, hw);
            let p = to_world(x, y);
            if k == 0 {
                pb.move_to(p[0] as f32, p[1] as f32)
            } else {
                pb.line_to(p[0] as f32, p[1] as f32)
            }
        }
        if let Some(grain) = pb.finish() {
            pixmap.stroke_path(&grain, &paint_solid(dark, 0.55), &stroke(0.35), t, None);
        }
    }
    pixmap.stroke_path(&path, &paint_solid(dark, 0.8), &stroke(0.4), t, None);
}

/// Renders the camera image for `world` and `scene`; `rng` supplies this image's
/// exposure jitter and sensor noise.
pub fn render(
    world: &World,
    scene: &Scene,
    params: &crate::params::SimParams,
    rng: &mut impl Rng,
) -> RgbImage {
    let camera: &CameraParams = &params.camera;
    let size = camera.resolution_px;
    // Resolution is validated to 16..=1024, so the pixmap can always be made.
    let (Some(mut pixmap), Some(full)) = (
        Pixmap::new(size, size),
        tiny_skia::Rect::from_xywh(0.0, 0.0, size as f32, size as f32),
    ) else {
        return RgbImage {
            width: size,
            height: size,
            data: vec![0; (size * size * 3) as usize],
        };
    };
    let px_per_mm = f64::from(size) / camera.field_of_view_mm;
    let half = f64::from(size) / 2.0;
    // World (mm) → pixels, with the tool axis at the image centre.
    let t = Transform::from_row(
        px_per_mm as f32,
        0.0,
        0.0,
        px_per_mm as f32,
        (half - px_per_mm * world.tool_mm[0]) as f32,
        (half - px_per_mm * world.tool_mm[1]) as f32,
    );
    draw_cover(&mut pixmap, t, scene);
    let w = &params.world;
    if let Some(neighbour) = scene.neighbour_mm {
        let yaw = scene.neighbour_yaw_rad;
        let (af, wd) = (w.bolt_across_flats_mm, w.washer_diameter_mm);
        draw_bolt(&mut pixmap, t, neighbour, yaw, scene, af, wd);
    }
    if !world.bolt_removed {
        let yaw = scene.bolt_yaw_rad;
        let (af, wd) = (w.bolt_across_flats_mm, w.washer_diameter_mm);
        draw_bolt(&mut pixmap, t, world.bolt_true_mm, yaw, scene, af, wd);
    }
    if let Some(block) = &world.obstacle {
        draw_block(&mut pixmap, t, block, scene);
    }
    draw_lighting(&mut pixmap, full, scene, half, camera.difficulty, rng);
    draw_vignette(&mut pixmap, full, half);
    RgbImage {
        width: size,
        height: size,
        data: sensor(&pixmap, camera.difficulty, rng),
    }
}

/// The brushed cover: base colour, brushing streaks and the stamped rib.
fn draw_cover(pixmap: &mut Pixmap, t: Transform, scene: &Scene) {
    let base = [
        scene.cover_level + scene.cover_tint[0],
        scene.cover_level + scene.cover_tint[1],
        scene.cover_level + scene.cover_tint[2],
    ];
    pixmap.fill(rgba(base, 1.0));
    for streak in &scene.streaks {
        let end = [
            streak.start_mm[0] + streak.length_mm * streak.angle_rad.cos(),
            streak.start_mm[1] + streak.length_mm * streak.angle_rad.sin(),
        ];
        let mut pb = PathBuilder::new();
        pb.move_to(streak.start_mm[0] as f32, streak.start_mm[1] as f32);
        pb.line_to(end[0] as f32, end[1] as f32);
        if let Some(path) = pb.finish() {
            let shade = grey(scene.cover_level + streak.shade);
            pixmap.stroke_path(&path, &paint_solid(shade, 0.5), &stroke(0.25), t, None);
        }
    }
    let Some((at, along)) = scene.rib else {
        return;
    };
    // A stamped rib: a dark groove with a lit edge beside it.
    let d = [along.cos() * 80.0, along.sin() * 80.0];
    let normal = [-along.sin(), along.cos()];
    for (offset, level, alpha, width) in [(0.0, 60.0, 0.7, 0.9), (0.8, 215.0, 0.6, 0.5)] {
        let mut pb = PathBuilder::new();
        let a = [
            at[0] - d[0] + normal[0] * offset,
            at[1] - d[1] + normal[1] * offset,
        ];
        let b = [
            at[0] + d[0] + normal[0] * offset,
            at[1] + d[1] + normal[1] * offset,
        ];
        pb.move_to(a[0] as f32, a[1] as f32);
        pb.line_to(b[0] as f32, b[1] as f32);
        if let Some(path) = pb.finish() {
            pixmap.stroke_path(
                &path,
                &paint_solid(grey(level), alpha),
                &stroke(width),
                t,
                None,
            );
        }
    }
}

/// Uneven lighting across the view, stronger with difficulty (one draw from `rng`).
fn draw_lighting(
    pixmap: &mut Pixmap,
    full: tiny_skia::Rect,
    scene: &Scene,
    half: f64,
    difficulty: f64,
    rng: &mut impl Rng,
) {
    let strength = (0.12 + 0.35 * difficulty) * rng.gen_range(0.5..1.0);
    let light = [
        scene.light_angle_rad.cos() * half,
        scene.light_angle_rad.sin() * half,
    ];
    if let Some(shader) = LinearGradient::new(
        Point::from_xy((half + light[0]) as f32, (half + light[1]) as f32),
        Point::from_xy((half - light[0]) as f32, (half - light[1]) as f32),
        vec![
            GradientStop::new(0.0, rgba(grey(255.0), strength * 0.5)),
            GradientStop::new(1.0, rgba(grey(0.0), strength)),
        ],
        SpreadMode::Pad,
        Transform::identity(),
    ) {
        fill_shaded(pixmap, full, shader);
    }
}

/// Vignette of the lens and the socket rim around the view.
fn draw_vignette(pixmap: &mut Pixmap, full: tiny_skia::Rect, half: f64) {
    if let Some(shader) = RadialGradient::new(
        Point::from_xy(half as f32, half as f32),
        Point::from_xy(half as f32, half as f32),
        (half * 1.45) as f32,
        vec![
            GradientStop::new(0.6, rgba(grey(0.0), 0.0)),
            GradientStop::new(1.0, rgba(grey(0.0), 0.55)),
        ],
        SpreadMode::Pad,
        Transform::identity(),
    ) {
        fill_shaded(pixmap, full, shader);
    }
}

fn fill_shaded(pixmap: &mut Pixmap, full: tiny_skia::Rect, shader: tiny_skia::Shader<'_>) {
    let paint = Paint {
        shader,
        anti_alias: true,
        ..Paint::default()
    };
    pixmap.fill_rect(full, &paint, Transform::identity(), None);
}

/// The sensor: exposure and contrast jitter, then per-pixel noise; rgb8 bytes.
fn sensor(pixmap: &Pixmap, difficulty: f64, rng: &mut impl Rng) -> Vec<u8> {
    let exposure: f64 = rng.gen_range(-1.0..1.0) * 18.0 * difficulty;
    let contrast: f64 = 1.0 + rng.gen_range(-1.0..1.0) * 0.25 * difficulty;
    let noise_sigma = 1.5 + 9.0 * difficulty;
    let mut data = Vec::with_capacity(pixmap.pixels().len() * 3);
    for px in pixmap.pixels() {
        // Opaque background: premultiplied equals straight colour.
        for v in [px.red(), px.green(), px.blue()] {
            let n: f64 = StandardNormal.sample(rng);
            let value = (f64::from(v) - 128.0) * contrast + 128.0 + exposure + n * noise_sigma;
            data.push(value.round().clamp(0.0, 255.0) as u8);
        }
    }
    data
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::SimParams;
    use crate::scenario::setup_episode;
    use crate::world::Obstacle;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Pixels that differ between two renders made with the same noise stream.
    fn changed_pixels(a: &RgbImage, b: &RgbImage, threshold: i32) -> Vec<(f64, f64)> {
        let w = a.width as usize;
        (0..a.data.len() / 3)
            .filter(|&i| {
                (0..3)
                    .map(|c| (i32::from(a.data[i * 3 + c]) - i32::from(b.data[i * 3 + c])).abs())
                    .sum::<i32>()
                    > threshold
            })
            .map(|i| ((i % w) as f64, (i / w) as f64))
            .collect()
    }

    fn centroid(points: &[(f64, f64)]) -> (f64, f64) {
        let n = points.len() as f64;
        (
            points.iter().map(|p| p.0).sum::<f64>() / n,
            points.iter().map(|p| p.1).sum::<f64>() / n,
        )
    }

    fn render_seeded(world: &World, scene: &Scene, params: &SimParams) -> RgbImage {
        render(world, scene, params, &mut ChaCha8Rng::seed_from_u64(99))
    }

    #[test]
    fn the_bolt_appears_where_its_offset_puts_it() {
        let mut params = SimParams::default();
        params.world.neighbour_distance_mm = [60.0, 60.0];
        let setup = setup_episode(&params, 1, 0);
        let px_per_mm = f64::from(params.camera.resolution_px) / params.camera.field_of_view_mm;
        let half = f64::from(params.camera.resolution_px) / 2.0;
        // The washer's shadow shifts the centroid a little towards the shadow side, the
        // same at every offset, so the test compares centroids with the one at offset 0.
        let centroid_at = |offset: [f64; 2]| {
            let mut world = setup.world.clone();
            world.obstacle = None;
            world.tool_mm = crate::world::sub(world.bolt_true_mm, offset);
            let with_bolt = render_seeded(&world, &setup.scene, &params);
            world.bolt_removed = true;
            let without = render_seeded(&world, &setup.scene, &params);
            centroid(&changed_pixels(&with_bolt, &without, 30))
        };
        let (c0x, c0y) = centroid_at([0.0, 0.0]);
        assert!(
            (c0x - (half - 0.5)).abs() < 2.5 && (c0y - (half - 0.5)).abs() < 2.5,
            "centred bolt at ({c0x:.2}, {c0y:.2})"
        );
        for offset in [[2.0, 0.0], [-3.0, 1.5], [0.5, -4.0]] {
            let (cx, cy) = centroid_at(offset);
            let (ex, ey) = (c0x + offset[0] * px_per_mm, c0y + offset[1] * px_per_mm);
            assert!(
                (cx - ex).abs() < 0.75 && (cy - ey).abs() < 0.75,
                "offset {offset:?}: centroid ({cx:.2}, {cy:.2}), expected ({ex:.2}, {ey:.2})"
            );
        }
    }

    #[test]
    fn an_obstacle_is_visible_on_its_side() {
        let params = SimParams::default();
        let setup = setup_episode(&params, 2, 0);
        let mut world = setup.world.clone();
        world.tool_mm = world.bolt_true_mm;
        world.obstacle = None;
        let clear = render_seeded(&world, &setup.scene, &params);
        let block = Obstacle {
            center_mm: crate::world::add(world.bolt_true_mm, [16.0, 0.0]),
            length_mm: 12.0,
            width_mm: 20.0,
            yaw_rad: 0.0,
        };
        world.obstacle = Some(block);
        let blocked = render_seeded(&world, &setup.scene, &params);
        let changed = changed_pixels(&clear, &blocked, 30);
        assert!(changed.len() > 200, "only {} pixels changed", changed.len());
        let (cx, _) = centroid(&changed);
        assert!(cx > 48.0, "block is on the right, centroid x {cx:.1}");
    }

    #[test]
    fn images_have_the_configured_size_and_encode_as_png() {
        let mut params = SimParams::default();
        params.camera.resolution_px = 256;
        let setup = setup_episode(&params, 3, 0);
        let img = render_seeded(&setup.world, &setup.scene, &params);
        assert_eq!(
            (img.width, img.height, img.data.len()),
            (256, 256, 256 * 256 * 3)
        );
        let png = img.to_png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
