//! Output files. Every file is written under a temporary name in its final
//! directory and renamed into place when complete, so a reader never sees a
//! half-written file; except the statistics and traces ([`LineLog`]), which
//! grow in place by whole rows, so that a killed run leaves them.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use blaze_kernels::contact_model::ContactHistory;

use crate::backend::{ParticleRow, StepStats};
use crate::engine::model::ContactRecord;
use crate::engine::plan::StatKind;
use crate::error::{Error, Result};

/// A file being written; it appears under its name on [`AtomicFile::commit`].
pub struct AtomicFile {
    tmp: PathBuf,
    path: PathBuf,
    out: BufWriter<File>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<Self> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.partial"));
        let file = File::create(&tmp).map_err(|source| Error::Write {
            path: tmp.clone(),
            source,
        })?;
        Ok(AtomicFile {
            tmp,
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        })
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        self.out.write_all(bytes).map_err(|source| Error::Write {
            path: self.tmp.clone(),
            source,
        })
    }

    pub fn write_line(&mut self, line: &str) -> Result<()> {
        self.write_all(line.as_bytes())?;
        self.write_all(b"\n")
    }

    pub fn commit(mut self) -> Result<()> {
        self.out.flush().map_err(|source| Error::Write {
            path: self.tmp.clone(),
            source,
        })?;
        std::fs::rename(&self.tmp, &self.path).map_err(|source| Error::Write {
            path: self.path.clone(),
            source,
        })
    }
}

/// A file written under its final name as the run goes, whole lines at a
/// time: lines gather in memory and go to the file together at
/// [`LineLog::flush`], so a run killed at any moment leaves the rows up to
/// its last flush (and at worst one torn last line, which a resume skips).
pub struct LineLog {
    path: PathBuf,
    file: File,
    pending: Vec<u8>,
}

impl LineLog {
    pub fn create(path: &Path) -> Result<Self> {
        let file = File::create(path).map_err(|source| Error::Write {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(LineLog {
            path: path.to_path_buf(),
            file,
            pending: Vec::new(),
        })
    }

    pub fn write_line(&mut self, line: &str) -> Result<()> {
        self.pending.extend_from_slice(line.as_bytes());
        self.pending.push(b'\n');
        Ok(())
    }

    /// Hands the lines so far to the file.
    pub fn flush(&mut self) -> Result<()> {
        let r = self.file.write_all(&self.pending);
        self.pending.clear();
        r.map_err(|source| Error::Write {
            path: self.path.clone(),
            source,
        })
    }

    /// Flushes and syncs the file (before a checkpoint that counts on it).
    pub fn sync(&mut self) -> Result<()> {
        self.flush()?;
        self.file.sync_data().map_err(|source| Error::Write {
            path: self.path.clone(),
            source,
        })
    }
}

/// The complete lines of a file a [`LineLog`] wrote (a torn last line,
/// from a kill, left out).
pub fn complete_lines(text: &str) -> impl Iterator<Item = &str> {
    let end = text.rfind('\n').map_or(0, |k| k + 1);
    text[..end].lines()
}

/// Writes a whole file atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// A parsed `stats.csv`.
pub struct StatsTable {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl StatsTable {
    pub fn read(path: &Path) -> Result<StatsTable> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::SceneSyntax {
            file: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, path)
    }

    /// Parses the text of `path`, already read.
    pub fn parse(text: &str, path: &Path) -> Result<StatsTable> {
        let bad = |reason: String| Error::SceneSyntax {
            file: path.display().to_string(),
            message: reason,
        };
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| bad("empty file".into()))?
            .split(',')
            .map(String::from)
            .collect();
        if header.first().map(String::as_str) != Some("step")
            || header.get(1).map(String::as_str) != Some("time_s")
        {
            return Err(bad(
                "not a blaze stats.csv (its header must start with step,time_s)".into(),
            ));
        }
        let mut rows = Vec::new();
        for (k, l) in lines.enumerate() {
            let row: Vec<f64> = l
                .split(',')
                .map(|v| v.parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| bad(format!("line {}: not a row of numbers: {l}", k + 2)))?;
            if row.len() != header.len() {
                return Err(bad(format!(
                    "line {}: {} values for {} columns",
                    k + 2,
                    row.len(),
                    header.len()
                )));
            }
            rows.push(row);
        }
        Ok(StatsTable { header, rows })
    }

    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.header.iter().position(|h| h == name)?;
        Some(self.rows.iter().map(|r| r[k]).collect())
    }
}

pub fn stats_header(kinds: &[StatKind]) -> String {
    let mut cols = vec!["step", "time_s"];
    for k in kinds {
        cols.extend_from_slice(k.columns());
    }
    cols.join(",")
}

pub fn stats_line(s: &StepStats, kinds: &[StatKind]) -> String {
    let mut out = format!("{},{:.9e}", s.step, s.time);
    for k in kinds {
        let vals: Vec<String> = match k {
            StatKind::KeTrans => vec![format!("{:.9e}", s.ke_trans)],
            StatKind::KeRot => vec![format!("{:.9e}", s.ke_rot)],
            StatKind::PeGrav => vec![format!("{:.9e}", s.pe_grav)],
            StatKind::Contacts => vec![s.contacts.to_string()],
            StatKind::WallContacts => vec![s.wall_contacts.to_string()],
            StatKind::Coordination => vec![format!("{:.6}", s.coordination)],
            StatKind::MaxOverlap => vec![format!("{:.6e}", s.max_overlap)],
            StatKind::MaxOverlapRatio => vec![format!("{:.6e}", s.max_overlap_ratio)],
            StatKind::MaxSpeed => vec![format!("{:.6e}", s.max_speed)],
            StatKind::CentreOfMass => s.com.iter().map(|x| format!("{x:.9e}")).collect(),
            StatKind::Discharge => vec![
                s.discharged.to_string(),
                format!("{:.9e}", s.discharged_mass),
                format!("{:.6e}", s.flow_rate),
            ],
            StatKind::ContactOverflow => vec![s.history_overflow.to_string()],
        };
        for v in vals {
            out.push(',');
            out.push_str(&v);
        }
    }
    out
}

pub const PARTICLE_HEADER: &str = "id,type,x_m,y_m,z_m,vx_m_per_s,vy_m_per_s,vz_m_per_s,qw,qx,qy,qz,wx_rad_per_s,wy_rad_per_s,wz_rad_per_s";

/// One particle's row. The position is printed in full (the shortest
/// decimal that reads back as the same f64), since in f32 it is a
/// compensated pair, `pos + carry` (`State::pos_carry`), which a resumed
/// run splits back exactly; the rest are f32 numbers, which ten digits
/// give back exactly.
pub fn particle_line(r: &ParticleRow) -> String {
    format!(
        "{},{},{:e},{:e},{:e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}",
        r.id,
        r.ptype,
        r.pos[0],
        r.pos[1],
        r.pos[2],
        r.vel[0],
        r.vel[1],
        r.vel[2],
        r.quat[0],
        r.quat[1],
        r.quat[2],
        r.quat[3],
        r.angvel[0],
        r.angvel[1],
        r.angvel[2]
    )
}

/// Reads a snapshot written with [`PARTICLE_HEADER`] (`final.csv`); the
/// error names the file and the line.
pub fn read_particles(path: &Path) -> Result<Vec<ParticleRow>> {
    let bad = |message: String| Error::SceneSyntax {
        file: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let mut lines = text.lines();
    if lines.next() != Some(PARTICLE_HEADER) {
        return Err(bad(format!(
            "not a blaze snapshot: the first line must be {PARTICLE_HEADER}"
        )));
    }
    let mut rows = Vec::new();
    for (k, l) in lines.enumerate() {
        let v: Vec<&str> = l.split(',').collect();
        let num = |i: usize| -> Result<f64> {
            v.get(i).and_then(|s| s.parse::<f64>().ok()).ok_or_else(|| {
                bad(format!(
                    "line {}: column {} is not a number: {l}",
                    k + 2,
                    i + 1
                ))
            })
        };
        if v.len() != 15 {
            return Err(bad(format!(
                "line {}: {} values, expected 15",
                k + 2,
                v.len()
            )));
        }
        let int = |i: usize| -> Result<u32> {
            v[i].parse::<u32>().map_err(|_| {
                bad(format!(
                    "line {}: column {} is not an id: {l}",
                    k + 2,
                    i + 1
                ))
            })
        };
        rows.push(ParticleRow {
            id: int(0)?,
            ptype: int(1)?,
            pos: [num(2)?, num(3)?, num(4)?],
            vel: [num(5)?, num(6)?, num(7)?],
            quat: [num(8)?, num(9)?, num(10)?, num(11)?],
            angvel: [num(12)?, num(13)?, num(14)?],
        });
    }
    Ok(rows)
}

/// `contacts.csv` of a checkpoint: the contact store, a record a line.
pub const CONTACTS_HEADER: &str =
    "id,partner,shear_x_m,shear_y_m,shear_z_m,roll_x_Nm,roll_y_Nm,roll_z_Nm,twist_rad";

/// Writes the contact store's records (`path` replaced atomically); each
/// number in full, so that a resumed run reads back the same values.
pub fn write_contacts(path: &Path, records: &[ContactRecord]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_line(CONTACTS_HEADER)?;
    for r in records {
        let h = &r.history;
        f.write_line(&format!(
            "{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            r.id, h.partner, h.shear.x, h.shear.y, h.shear.z, h.roll.x, h.roll.y, h.roll.z, h.twist
        ))?;
    }
    f.commit()
}

/// Reads `contacts.csv`; the error names the file and the line.
pub fn read_contacts(path: &Path) -> Result<Vec<ContactRecord>> {
    let bad = |message: String| Error::SceneSyntax {
        file: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let mut lines = text.lines();
    if lines.next() != Some(CONTACTS_HEADER) {
        return Err(bad(format!(
            "not a blaze contact store: the first line must be {CONTACTS_HEADER}"
        )));
    }
    let mut out = Vec::new();
    for (k, l) in lines.enumerate() {
        let v: Vec<&str> = l.split(',').collect();
        if v.len() != 9 {
            return Err(bad(format!(
                "line {}: {} values, expected 9",
                k + 2,
                v.len()
            )));
        }
        let num = |i: usize| -> Result<f64> {
            v[i].parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    bad(format!(
                        "line {}: column {} is not a finite number: {l}",
                        k + 2,
                        i + 1
                    ))
                })
        };
        let int = |i: usize| -> Result<u32> {
            v[i].parse::<u32>().map_err(|_| {
                bad(format!(
                    "line {}: column {} is not an integer: {l}",
                    k + 2,
                    i + 1
                ))
            })
        };
        out.push(ContactRecord {
            id: int(0)?,
            history: ContactHistory {
                partner: int(1)?,
                shear: glam::DVec3::new(num(2)?, num(3)?, num(4)?),
                roll: glam::DVec3::new(num(5)?, num(6)?, num(7)?),
                twist: num(8)?,
            },
        });
    }
    Ok(out)
}
