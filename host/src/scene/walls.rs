//! The `[[wall]]` section: planes, boxes (six planes, five if open-topped),
//! mesh files and generated hoppers (with their gates), and the check that
//! an entry holds only the fields of its kind.

use serde::Deserialize;

use super::{fmt3, Resolver};
use crate::engine::model::WallPlane;
use crate::error::Result;
use crate::scene::mesh::{check_mesh, hopper_triangles, HopperSpec, MeshWall};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WallSpec {
    #[serde(default)]
    name: Option<String>,
    kind: String,
    material: String,
    point: Option<[f64; 3]>,
    normal: Option<[f64; 3]>,
    pub(super) min: Option<[f64; 3]>,
    pub(super) max: Option<[f64; 3]>,
    #[serde(default)]
    open_top: bool,
    /// kind = "mesh": an STL or OBJ file, relative to the scene file.
    file: Option<String>,
    #[serde(default = "one")]
    scale: f64,
    #[serde(default)]
    offset: [f64; 3],
    /// kind = "hopper".
    outlet_centre: Option<[f64; 3]>,
    bin: Option<[f64; 2]>,
    outlet: Option<[f64; 2]>,
    height: Option<f64>,
    #[serde(default)]
    converging_height: f64,
    #[serde(default)]
    bottom_angle: f64,
    /// kind = "mesh" or "hopper": a gate over the outlet (hopper) or the
    /// whole mesh disappears at this time (s).
    gate_open: Option<f64>,
}

fn one() -> f64 {
    1.0
}

/// The walls: planes, and meshes whose rows of the wall-parameter table
/// follow the planes'.
pub(super) struct World {
    pub(super) walls: Vec<WallPlane>,
    pub(super) meshes: Vec<MeshWall>,
}

/// One entry's kind, material and name, which every expansion needs.
struct Entry<'w> {
    i: usize,
    w: &'w WallSpec,
    material: usize,
    name: String,
}

impl Resolver<'_> {
    /// Every wall entry expanded, in the scene's order; mesh walls'
    /// `wall_index` is still to be set (see [`World::number_meshes`]).
    pub(super) fn walls(&self, specs: &[WallSpec], materials: &[String]) -> Result<World> {
        let mut world = World {
            walls: Vec::new(),
            meshes: Vec::new(),
        };
        for (i, w) in specs.iter().enumerate() {
            let material =
                self.material_id(materials, format!("wall[{i}].material"), &w.material)?;
            let name = w.name.clone().unwrap_or_else(|| format!("wall[{i}]"));
            let e = Entry {
                i,
                w,
                material,
                name,
            };
            match w.kind.as_str() {
                "plane" => world.walls.push(self.plane(&e)?),
                "box" => world.walls.extend(self.wall_box(&e)?),
                "mesh" => world.meshes.push(self.mesh_file(&e)?),
                "hopper" => world.meshes.extend(self.hopper(&e)?),
                other => {
                    return Err(self.bad(
                        format!("wall[{i}].kind"),
                        format!("\"{other}\""),
                        "unknown wall kind (known: \"plane\", \"box\", \"mesh\", \"hopper\")",
                    ))
                }
            }
            self.fields_of_kind(&e)?;
        }
        Ok(world)
    }

    fn plane(&self, e: &Entry) -> Result<WallPlane> {
        let (i, w) = (e.i, e.w);
        let point = self.finite3(
            &format!("wall[{i}].point"),
            w.point.ok_or_else(|| {
                self.bad(
                    format!("wall[{i}].point"),
                    "missing",
                    "a plane needs a point",
                )
            })?,
        )?;
        let normal = self.finite3(
            &format!("wall[{i}].normal"),
            w.normal.ok_or_else(|| {
                self.bad(
                    format!("wall[{i}].normal"),
                    "missing",
                    "a plane needs a normal",
                )
            })?,
        )?;
        let len = normal.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(len > 0.0) {
            return Err(self.bad(
                format!("wall[{i}].normal"),
                fmt3(normal),
                "must be non-zero",
            ));
        }
        Ok(WallPlane {
            name: e.name.clone(),
            point,
            normal: [normal[0] / len, normal[1] / len, normal[2] / len],
            material: e.material,
            wall_index: i,
        })
    }

    /// A box's faces, each facing in.
    fn wall_box(&self, e: &Entry) -> Result<Vec<WallPlane>> {
        let (i, w) = (e.i, e.w);
        let (Some(min), Some(max)) = (w.min, w.max) else {
            return Err(self.bad(format!("wall[{i}]"), &e.name, "a box needs min and max"));
        };
        let min = self.finite3(&format!("wall[{i}].min"), min)?;
        let max = self.finite3(&format!("wall[{i}].max"), max)?;
        if !(0..3).all(|k| min[k] < max[k]) {
            return Err(self.bad(
                format!("wall[{i}].max"),
                fmt3(max),
                format!("must exceed min = {} on every axis", fmt3(min)),
            ));
        }
        let faces: [(&str, [f64; 3], [f64; 3]); 6] = [
            ("x-", min, [1.0, 0.0, 0.0]),
            ("x+", max, [-1.0, 0.0, 0.0]),
            ("y-", min, [0.0, 1.0, 0.0]),
            ("y+", max, [0.0, -1.0, 0.0]),
            ("z-", min, [0.0, 0.0, 1.0]),
            ("z+", max, [0.0, 0.0, -1.0]),
        ];
        Ok(faces
            .into_iter()
            .filter(|(face, _, _)| !(w.open_top && *face == "z+"))
            .map(|(face, point, normal)| WallPlane {
                name: format!("{}.{face}", e.name),
                point,
                normal,
                material: e.material,
                wall_index: i,
            })
            .collect())
    }

    /// A mesh file, scaled and offset, checked as a wall.
    fn mesh_file(&self, e: &Entry) -> Result<MeshWall> {
        let (i, w) = (e.i, e.w);
        let file = w.file.as_ref().ok_or_else(|| {
            self.bad(
                format!("wall[{i}].file"),
                "missing",
                "a mesh wall needs an STL or OBJ file",
            )
        })?;
        self.positive(&format!("wall[{i}].scale"), w.scale)?;
        let offset = self.finite3(&format!("wall[{i}].offset"), w.offset)?;
        let path = self.base_dir.join(file);
        let bad_file = |e: String| {
            self.bad(
                format!("wall[{i}].file"),
                format!("\"{}\"", path.display()),
                e,
            )
        };
        let tris = crate::scene::meshio::read_triangles(&path).map_err(bad_file)?;
        let tris: Vec<[[f64; 3]; 3]> = tris
            .iter()
            .map(|t| t.map(|v| [0, 1, 2].map(|k| v[k] * w.scale + offset[k])))
            .collect();
        let flags = check_mesh(&tris).map_err(bad_file)?;
        let opens_at = w
            .gate_open
            .map(|t| self.non_negative(&format!("wall[{i}].gate_open"), t))
            .transpose()?;
        Ok(MeshWall {
            name: e.name.clone(),
            material: e.material,
            wall_index: 0,
            triangles: tris,
            flags,
            opens_at,
        })
    }

    /// A hopper's walls, and its gate if it has one.
    fn hopper(&self, e: &Entry) -> Result<Vec<MeshWall>> {
        let (i, w, name) = (e.i, e.w, &e.name);
        let spec = self.hopper_spec(e)?;
        let (walls_t, gate_t) = hopper_triangles(&spec);
        let flags = check_mesh(&walls_t).map_err(|e| self.bad(format!("wall[{i}]"), name, e))?;
        let mut meshes = vec![MeshWall {
            name: name.clone(),
            material: e.material,
            wall_index: 0,
            triangles: walls_t,
            flags,
            opens_at: None,
        }];
        if let Some(t) = w.gate_open {
            let t = self.non_negative(&format!("wall[{i}].gate_open"), t)?;
            let flags = check_mesh(&gate_t).map_err(|e| self.bad(format!("wall[{i}]"), name, e))?;
            meshes.push(MeshWall {
                name: format!("{name}.gate"),
                material: e.material,
                wall_index: 0,
                triangles: gate_t,
                flags,
                opens_at: Some(t),
            });
        }
        Ok(meshes)
    }

    /// A hopper's dimensions, checked.
    fn hopper_spec(&self, e: &Entry) -> Result<HopperSpec> {
        let (i, w) = (e.i, e.w);
        let need = |f: &str| {
            self.bad(
                format!("wall[{i}].{f}"),
                "missing",
                "a hopper needs outlet_centre, bin, outlet and height",
            )
        };
        let centre = self.finite3(
            &format!("wall[{i}].outlet_centre"),
            w.outlet_centre.ok_or_else(|| need("outlet_centre"))?,
        )?;
        let bin = w.bin.ok_or_else(|| need("bin"))?;
        let outlet = w.outlet.ok_or_else(|| need("outlet"))?;
        let height = w.height.ok_or_else(|| need("height"))?;
        for k in 0..2 {
            self.positive(&format!("wall[{i}].bin[{k}]"), bin[k])?;
            self.positive(&format!("wall[{i}].outlet[{k}]"), outlet[k])?;
            if outlet[k] > bin[k] {
                return Err(self.bad(
                    format!("wall[{i}].outlet[{k}]"),
                    outlet[k],
                    format!("must not exceed bin[{k}] = {}", bin[k]),
                ));
            }
        }
        self.positive(&format!("wall[{i}].height"), height)?;
        self.non_negative(&format!("wall[{i}].converging_height"), w.converging_height)?;
        if !(w.bottom_angle.abs() < 45.0) {
            return Err(self.bad(
                format!("wall[{i}].bottom_angle"),
                w.bottom_angle,
                "must lie within (-45, 45) degrees",
            ));
        }
        if w.converging_height > 0.0 && w.bottom_angle != 0.0 {
            return Err(self.bad(
                format!("wall[{i}].bottom_angle"),
                w.bottom_angle,
                "a tilted bottom needs converging_height = 0 (a flat bottom)",
            ));
        }
        Ok(HopperSpec {
            outlet_centre: centre,
            bin,
            outlet,
            height,
            converging_height: w.converging_height,
            bottom_angle_deg: w.bottom_angle,
        })
    }

    /// Fields that belong to another kind of wall are refused, not ignored.
    fn fields_of_kind(&self, e: &Entry) -> Result<()> {
        let (w, kind) = (e.w, e.w.kind.as_str());
        let misplaced = [
            (
                kind != "mesh" && w.file.is_some(),
                "file belongs to kind = \"mesh\"",
            ),
            (
                kind != "hopper"
                    && (w.outlet_centre.is_some()
                        || w.bin.is_some()
                        || w.outlet.is_some()
                        || w.height.is_some()),
                "outlet_centre, bin, outlet and height belong to kind = \"hopper\"",
            ),
            (
                !matches!(kind, "mesh" | "hopper") && w.gate_open.is_some(),
                "gate_open belongs to kind = \"mesh\" or \"hopper\"",
            ),
            (
                kind != "plane" && (w.point.is_some() || w.normal.is_some()),
                "point and normal belong to kind = \"plane\"",
            ),
            (
                kind != "box" && (w.min.is_some() || w.max.is_some() || w.open_top),
                "min, max and open_top belong to kind = \"box\"",
            ),
        ];
        match misplaced.into_iter().find(|(wrong, _)| *wrong) {
            Some((_, reason)) => Err(self.bad(format!("wall[{}]", e.i), &e.name, reason)),
            None => Ok(()),
        }
    }
}

impl World {
    /// Mesh walls' rows of the wall-parameter table follow the planes'.
    pub(super) fn number_meshes(&mut self) {
        for (k, m) in self.meshes.iter_mut().enumerate() {
            m.wall_index = self.walls.len() + k;
        }
    }
}
