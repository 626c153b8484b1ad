//! Headless rendering on the CPU: each particle drawn as its real shape by
//! ray casting (a sphere analytically, a convex polyhedron by clipping the
//! ray against its face planes) inside its projected bounding box, with a
//! depth buffer, Lambert shading under a headlight, and mesh walls as
//! depth-tested wireframe. Written as PNG.

use std::path::Path;

use glam::{DQuat, DVec3};
use rayon::prelude::*;

use crate::backend::ParticleRow;
use crate::engine::model::Model;
use crate::error::{Error, Result};
use crate::io::output::write_atomic;

/// What sets a particle's colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorBy {
    /// Particle type (one colour per type).
    Type,
    /// Speed, blue (at rest) to red (the fastest in the frame, or
    /// `speed_max`).
    Speed,
    /// Bands of ids in creation order (`layers` of them): scenes build their
    /// particles bottom up, so bands are the initial layers.
    Layer,
}

impl std::str::FromStr for ColorBy {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "type" => Ok(ColorBy::Type),
            "speed" => Ok(ColorBy::Speed),
            "layer" => Ok(ColorBy::Layer),
            _ => Err(format!("\"{s}\": expected type, speed or layer")),
        }
    }
}

/// Camera and image settings (the scene's `[render]` section).
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSpec {
    pub eye: [f64; 3],
    pub look_at: [f64; 3],
    pub up: [f64; 3],
    /// Vertical field of view (degrees).
    pub fov: f64,
    pub width: u32,
    pub height: u32,
    pub color: ColorBy,
    pub layers: u32,
    /// Speed at the top of the colour scale (m/s); 0: the frame's fastest.
    pub speed_max: f64,
}

impl RenderSpec {
    /// A view of the whole domain from the front (-y), slightly above.
    pub fn framing(lo: [f64; 3], hi: [f64; 3]) -> Self {
        let c = DVec3::from_array(lo).midpoint(DVec3::from_array(hi));
        let size = (DVec3::from_array(hi) - DVec3::from_array(lo))
            .length()
            .max(1e-6);
        let eye = c + DVec3::new(0.0, -1.6 * size, 0.35 * size);
        RenderSpec {
            eye: eye.to_array(),
            look_at: c.to_array(),
            up: [0.0, 0.0, 1.0],
            fov: 35.0,
            width: 800,
            height: 600,
            color: ColorBy::Type,
            layers: 6,
            speed_max: 0.0,
        }
    }
}

const PALETTE: [[f64; 3]; 8] = [
    [0.90, 0.30, 0.25],
    [0.25, 0.55, 0.90],
    [0.95, 0.80, 0.20],
    [0.30, 0.75, 0.35],
    [0.65, 0.40, 0.85],
    [0.95, 0.55, 0.15],
    [0.35, 0.80, 0.85],
    [0.85, 0.45, 0.65],
];

/// Blue to cyan to yellow to red over s in [0, 1].
fn heat(s: f64) -> [f64; 3] {
    let s = s.clamp(0.0, 1.0);
    let stops = [
        [0.15, 0.25, 0.85],
        [0.2, 0.8, 0.85],
        [0.95, 0.85, 0.2],
        [0.9, 0.2, 0.15],
    ];
    let x = s * 3.0;
    let k = (x.floor() as usize).min(2);
    let f = x - k as f64;
    [0, 1, 2].map(|c| stops[k][c] * (1.0 - f) + stops[k + 1][c] * f)
}

struct Camera {
    eye: DVec3,
    fwd: DVec3,
    right: DVec3,
    up: DVec3,
    /// Pixels per unit of tan(angle).
    focal: f64,
    w: u32,
    h: u32,
}

impl Camera {
    fn new(r: &RenderSpec) -> Result<Camera> {
        let eye = DVec3::from_array(r.eye);
        let fwd = (DVec3::from_array(r.look_at) - eye).normalize_or_zero();
        let right = fwd.cross(DVec3::from_array(r.up)).normalize_or_zero();
        if fwd == DVec3::ZERO
            || right == DVec3::ZERO
            || !(r.fov > 0.0 && r.fov < 170.0)
            || r.width == 0
            || r.height == 0
        {
            return Err(Error::BadOption {
                option: "render".into(),
                value: format!("{r:?}"),
                reason: "the camera needs eye != look_at, an up not along the view, 0 < fov < 170 and a non-empty image"
                    .into(),
            });
        }
        let up = right.cross(fwd);
        let focal = 0.5 * r.height as f64 / (0.5 * r.fov.to_radians()).tan();
        Ok(Camera {
            eye,
            fwd,
            right,
            up,
            focal,
            w: r.width,
            h: r.height,
        })
    }

    /// Pixel coordinates and depth of a point.
    fn project(&self, p: DVec3) -> Option<(f64, f64, f64)> {
        let d = p - self.eye;
        let z = d.dot(self.fwd);
        if z <= 1e-9 {
            return None;
        }
        let x = 0.5 * self.w as f64 + self.focal * d.dot(self.right) / z;
        let y = 0.5 * self.h as f64 - self.focal * d.dot(self.up) / z;
        Some((x, y, z))
    }

    fn ray(&self, px: f64, py: f64) -> DVec3 {
        let x = (px - 0.5 * self.w as f64) / self.focal;
        let y = (0.5 * self.h as f64 - py) / self.focal;
        (self.fwd + self.right * x + self.up * y).normalize()
    }
}

/// A particle ready to draw.
struct Body {
    pos: DVec3,
    rot: DQuat,
    radius: f64,
    shape: u32,
    color: [f64; 3],
    /// Screen box.
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
}

/// Ray (origin o, unit direction d) against a convex polyhedron in its body
/// frame: entry distance and outward normal, by clipping against each face.
fn hit_polyhedron(
    o: DVec3,
    d: DVec3,
    hull: &crate::scene::shapes::ConvexHull,
) -> Option<(f64, DVec3)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    let mut n0 = DVec3::ZERO;
    for f in &hull.faces {
        let n = DVec3::from_array(f.normal);
        let denom = n.dot(d);
        let dist = f.offset - n.dot(o);
        if denom.abs() < 1e-15 {
            if dist < 0.0 {
                return None;
            }
            continue;
        }
        let t = dist / denom;
        if denom < 0.0 {
            if t > t0 {
                t0 = t;
                n0 = n;
            }
        } else if t < t1 {
            t1 = t;
        }
        if t0 > t1 {
            return None;
        }
    }
    if n0 == DVec3::ZERO {
        return None;
    }
    Some((t0, n0))
}

fn hit_sphere(o: DVec3, d: DVec3, c: DVec3, r: f64) -> Option<(f64, DVec3)> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.length_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    if t <= 0.0 {
        return None;
    }
    Some((t, (o + d * t - c) / r))
}

/// An RGB image.
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// Draws `rows` (removed particles skipped) with the model's shapes and mesh
/// walls; gates only while closed at `time` (never when it is unknown).
pub fn render(
    model: &Model,
    rows: &[ParticleRow],
    spec: &RenderSpec,
    time: Option<f64>,
) -> Result<Image> {
    let cam = Camera::new(spec)?;
    let (w, h) = (spec.width, spec.height);
    let vmax = if spec.speed_max > 0.0 {
        spec.speed_max
    } else {
        rows.iter()
            .map(|r| DVec3::from_array(r.vel).length())
            .fold(0.0, f64::max)
            .max(1e-12)
    };
    let n = rows.len().max(1) as f64;
    let bodies: Vec<Body> = rows
        .par_iter()
        .filter_map(|r| {
            let ty = model.types.get(r.ptype as usize)?;
            let pos = DVec3::from_array(r.pos);
            let (cx, cy, z) = cam.project(pos)?;
            if z <= ty.radius {
                return None;
            }
            // Conservative: the sphere's silhouette lies within this radius.
            let rp = cam.focal * ty.radius / (z - ty.radius) * 1.15 + 1.0;
            let clampx = |v: f64| v.clamp(0.0, w as f64 - 1.0) as u32;
            let clampy = |v: f64| v.clamp(0.0, h as f64 - 1.0) as u32;
            if cx + rp < 0.0 || cy + rp < 0.0 || cx - rp >= w as f64 || cy - rp >= h as f64 {
                return None;
            }
            let color = match spec.color {
                ColorBy::Type => PALETTE[r.ptype as usize % PALETTE.len()],
                ColorBy::Speed => heat(DVec3::from_array(r.vel).length() / vmax),
                ColorBy::Layer => {
                    let band = (r.id as f64 / n * spec.layers.max(1) as f64).floor() as usize;
                    PALETTE[band % PALETTE.len()]
                }
            };
            let [qw, qx, qy, qz] = r.quat;
            Some(Body {
                pos,
                rot: DQuat::from_xyzw(qx, qy, qz, qw).normalize(),
                radius: ty.radius,
                shape: ty.shape,
                color,
                x0: clampx(cx - rp),
                x1: clampx(cx + rp),
                y0: clampy(cy - rp),
                y1: clampy(cy + rp),
            })
        })
        .collect();
    // Bin bodies into bands of rows, then draw each band in parallel.
    const BAND: u32 = 16;
    let n_bands = h.div_ceil(BAND) as usize;
    let mut bins: Vec<Vec<usize>> = vec![Vec::new(); n_bands];
    for (k, b) in bodies.iter().enumerate() {
        for band in (b.y0 / BAND)..=(b.y1 / BAND) {
            bins[band as usize].push(k);
        }
    }
    let light = (-cam.fwd + cam.up * 0.5 - cam.right * 0.3).normalize();
    let mut depth = vec![f64::INFINITY; (w * h) as usize];
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    // Background: a vertical grey gradient.
    for y in 0..h {
        let g = (235.0 - 40.0 * y as f64 / h as f64) as u8;
        for x in 0..w {
            let i = ((y * w + x) * 3) as usize;
            rgb[i..i + 3].copy_from_slice(&[g, g, g.saturating_add(8)]);
        }
    }
    depth
        .par_chunks_mut((w * BAND) as usize)
        .zip(rgb.par_chunks_mut((w * BAND * 3) as usize))
        .enumerate()
        .for_each(|(band, (dep, col))| {
            let y_start = band as u32 * BAND;
            for &k in &bins[band] {
                let b = &bodies[k];
                let hull = if b.shape == 0 {
                    None
                } else {
                    model.shapes.get(b.shape as usize - 1)
                };
                let inv = b.rot.inverse();
                for y in b.y0.max(y_start)..=b.y1.min(y_start + BAND - 1) {
                    for x in b.x0..=b.x1 {
                        let d = cam.ray(x as f64 + 0.5, y as f64 + 0.5);
                        let hit = match hull {
                            None => hit_sphere(cam.eye, d, b.pos, b.radius),
                            Some(hull) => hit_polyhedron(inv * (cam.eye - b.pos), inv * d, hull)
                                .map(|(t, n)| (t, b.rot * n)),
                        };
                        let Some((t, normal)) = hit else { continue };
                        let i = ((y - y_start) * w + x) as usize;
                        if t < dep[i] {
                            dep[i] = t;
                            let shade = 0.3 + 0.7 * normal.dot(light).max(0.0);
                            let c = b.color.map(|c| (255.0 * (c * shade).clamp(0.0, 1.0)) as u8);
                            col[3 * i..3 * i + 3].copy_from_slice(&c);
                        }
                    }
                }
            }
        });
    // Mesh walls: depth-tested edges.
    for m in &model.meshes {
        if let Some(at) = m.opens_at {
            if time.is_none_or(|t| t >= at) {
                continue;
            }
        }
        for (a, b) in outline(&m.triangles) {
            draw_line(
                &cam,
                DVec3::from_array(a),
                DVec3::from_array(b),
                &mut depth,
                &mut rgb,
                [70, 70, 80],
            );
        }
    }
    Ok(Image {
        width: w,
        height: h,
        rgb,
    })
}

/// The edges of a mesh worth drawing: those not shared by two coplanar
/// triangles (the diagonals of flat quads).
fn outline(tris: &[[[f64; 3]; 3]]) -> Vec<([f64; 3], [f64; 3])> {
    use std::collections::HashMap;
    let key = |p: [f64; 3]| p.map(|c| (c * 1e9).round() as i64);
    let normal = |t: &[[f64; 3]; 3]| {
        let (a, b, c) = (
            DVec3::from_array(t[0]),
            DVec3::from_array(t[1]),
            DVec3::from_array(t[2]),
        );
        (b - a).cross(c - a).normalize_or_zero()
    };
    // Each edge by its rounded ends: its ends and the normals of its faces.
    type Edge = ([f64; 3], [f64; 3]);
    type Key = ([i64; 3], [i64; 3]);
    let mut edges: HashMap<Key, (Edge, Vec<DVec3>)> = HashMap::new();
    for t in tris {
        let n = normal(t);
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            let (ka, kb) = (key(a), key(b));
            let k = if ka < kb { (ka, kb) } else { (kb, ka) };
            edges.entry(k).or_insert(((a, b), Vec::new())).1.push(n);
        }
    }
    edges
        .into_values()
        .filter(|(_, ns)| !(ns.len() == 2 && ns[0].dot(ns[1]).abs() > 1.0 - 1e-9))
        .map(|(e, _)| e)
        .collect()
}

fn draw_line(cam: &Camera, a: DVec3, b: DVec3, depth: &mut [f64], rgb: &mut [u8], c: [u8; 3]) {
    let (Some(pa), Some(pb)) = (cam.project(a), cam.project(b)) else {
        return;
    };
    let len = ((pb.0 - pa.0).powi(2) + (pb.1 - pa.1).powi(2)).sqrt();
    let steps = (len.ceil() as usize).clamp(1, 20_000);
    for k in 0..=steps {
        let f = k as f64 / steps as f64;
        let p = a + (b - a) * f;
        let (x, y) = (pa.0 + (pb.0 - pa.0) * f, pa.1 + (pb.1 - pa.1) * f);
        if x < 0.0 || y < 0.0 || x >= cam.w as f64 || y >= cam.h as f64 {
            continue;
        }
        let i = (y as u32 * cam.w + x as u32) as usize;
        let t = (p - cam.eye).length();
        if t <= depth[i] {
            rgb[3 * i..3 * i + 3].copy_from_slice(&c);
        }
    }
}

/// Writes `img` as a PNG, atomically.
pub fn write_png(img: &Image, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, img.width, img.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let fail = |e: png::EncodingError| {
            Error::Backend(format!("cannot encode {}: {e}", path.display()))
        };
        let mut wr = enc.write_header().map_err(fail)?;
        wr.write_image_data(&img.rgb).map_err(fail)?;
    }
    write_atomic(path, &bytes)
}
