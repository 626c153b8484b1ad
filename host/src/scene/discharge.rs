//! The `[discharge]` section: the height below which particles count as
//! discharged (and are removed, if asked), and the flow rate's window.

use serde::Deserialize;

use super::Resolver;
use crate::engine::model::Discharge;
use crate::error::Result;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DischargeSpec {
    /// Particles below this height count as discharged.
    z: f64,
    #[serde(default)]
    remove: bool,
    /// Window of the flow-rate average (s).
    #[serde(default = "default_window")]
    window: f64,
}

fn default_window() -> f64 {
    0.1
}

impl Resolver<'_> {
    pub(super) fn discharge(&self, spec: Option<&DischargeSpec>) -> Result<Option<Discharge>> {
        let Some(d) = spec else {
            return Ok(None);
        };
        if !d.z.is_finite() {
            return Err(self.bad("discharge.z", d.z, "must be finite"));
        }
        let window = self.positive("discharge.window", d.window)?;
        Ok(Some(Discharge {
            z: d.z,
            remove: d.remove,
            window,
        }))
    }
}
