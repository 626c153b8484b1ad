//! VTK output for ParaView: one `.vtu` unstructured grid per snapshot (raw
//! appended binary) and a `.pvd` series. Spheres are vertex cells at their
//! centres with a `radius` array for a Glyph filter; polyhedra are their
//! actual faces (polygon cells) in world coordinates. Every cell carries
//! the particle's id, type and speed; every point its radius and velocity.
//! Removed (discharged) particles are left out.

use std::path::Path;

use glam::{DQuat, DVec3};

use crate::backend::ParticleRow;
use crate::engine::model::Model;
use crate::error::Result;
use crate::io::output::write_atomic;

const VTK_VERTEX: u8 = 1;
const VTK_POLYGON: u8 = 7;

#[derive(Default)]
struct Arrays {
    points: Vec<f32>,
    point_radius: Vec<f32>,
    point_vel: Vec<f32>,
    connectivity: Vec<i64>,
    offsets: Vec<i64>,
    types: Vec<u8>,
    cell_id: Vec<i32>,
    cell_type: Vec<i32>,
    cell_speed: Vec<f32>,
}

/// The `.vtu` text (with its appended binary block) for one snapshot.
pub fn vtu_bytes(model: &Model, rows: &[ParticleRow]) -> Vec<u8> {
    let mut a = Arrays::default();
    for r in rows {
        let Some(ty) = model.types.get(r.ptype as usize) else {
            continue;
        };
        let pos = DVec3::from_array(r.pos);
        let vel = DVec3::from_array(r.vel);
        let add_point = |p: DVec3, a: &mut Arrays| -> i64 {
            let k = (a.points.len() / 3) as i64;
            a.points.extend(p.to_array().map(|c| c as f32));
            a.point_radius.push(ty.radius as f32);
            a.point_vel.extend(r.vel.map(|c| c as f32));
            k
        };
        let cell = |a: &mut Arrays, kind: u8| {
            a.offsets.push(a.connectivity.len() as i64);
            a.types.push(kind);
            a.cell_id.push(r.id as i32);
            a.cell_type.push(r.ptype as i32);
            a.cell_speed.push(vel.length() as f32);
        };
        match model.shapes.get((ty.shape as usize).wrapping_sub(1)) {
            None => {
                let k = add_point(pos, &mut a);
                a.connectivity.push(k);
                cell(&mut a, VTK_VERTEX);
            }
            Some(hull) => {
                let [qw, qx, qy, qz] = r.quat;
                let rot = DQuat::from_xyzw(qx, qy, qz, qw).normalize();
                let first = a.points.len() as i64 / 3;
                for v in &hull.vertices {
                    add_point(pos + rot * DVec3::from_array(*v), &mut a);
                }
                for f in &hull.faces {
                    a.connectivity
                        .extend(f.vertices.iter().map(|&v| first + v as i64));
                    cell(&mut a, VTK_POLYGON);
                }
            }
        }
    }
    // VTK's offsets are the end of each cell.
    let mut ends: Vec<i64> = a.offsets.iter().skip(1).copied().collect();
    ends.push(a.connectivity.len() as i64);

    let mut blob: Vec<u8> = Vec::new();
    let mut xml = String::new();
    let mut arr = |xml: &mut String, name: &str, ty: &str, comps: usize, bytes: &[u8]| {
        xml.push_str(&format!(
            "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{}\"/>\n",
            blob.len()
        ));
        blob.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
        blob.extend_from_slice(bytes);
    };
    let n_points = a.points.len() / 3;
    let n_cells = a.types.len();
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n");
    xml.push_str(&format!(
        "    <Piece NumberOfPoints=\"{n_points}\" NumberOfCells=\"{n_cells}\">\n"
    ));
    xml.push_str("      <Points>\n");
    arr(
        &mut xml,
        "Points",
        "Float32",
        3,
        bytemuck::cast_slice(&a.points),
    );
    xml.push_str("      </Points>\n      <Cells>\n");
    arr(
        &mut xml,
        "connectivity",
        "Int64",
        1,
        bytemuck::cast_slice(&a.connectivity),
    );
    arr(&mut xml, "offsets", "Int64", 1, bytemuck::cast_slice(&ends));
    arr(&mut xml, "types", "UInt8", 1, &a.types);
    xml.push_str("      </Cells>\n      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n");
    arr(
        &mut xml,
        "radius",
        "Float32",
        1,
        bytemuck::cast_slice(&a.point_radius),
    );
    arr(
        &mut xml,
        "velocity",
        "Float32",
        3,
        bytemuck::cast_slice(&a.point_vel),
    );
    xml.push_str("      </PointData>\n      <CellData Scalars=\"type\">\n");
    arr(&mut xml, "id", "Int32", 1, bytemuck::cast_slice(&a.cell_id));
    arr(
        &mut xml,
        "type",
        "Int32",
        1,
        bytemuck::cast_slice(&a.cell_type),
    );
    arr(
        &mut xml,
        "speed",
        "Float32",
        1,
        bytemuck::cast_slice(&a.cell_speed),
    );
    xml.push_str("      </CellData>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _");
    let mut out = xml.into_bytes();
    out.extend_from_slice(&blob);
    out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
    out
}

/// The `.pvd` series over `(time, file name)` entries.
pub fn pvd_text(entries: &[(f64, String)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\">\n  <Collection>\n",
    );
    for (t, f) in entries {
        s.push_str(&format!(
            "    <DataSet timestep=\"{t:.9e}\" part=\"0\" file=\"{f}\"/>\n"
        ));
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    s
}

/// Writes one snapshot's `.vtu`.
pub fn write_vtu(model: &Model, rows: &[ParticleRow], path: &Path) -> Result<()> {
    write_atomic(path, &vtu_bytes(model, rows))
}
