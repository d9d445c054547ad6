//! The robot's geometry as its controller parameters carry it: the effective diameter of each
//! wheel and the effective track width, which UMBmark measures and corrects.

use serde_json::{Map, Value, json};
use waylink_firmware::params::{controller_field, controller_index};
use waylink_host::umbmark::Geometry;
use waylink_protocol::ControllerParams;

use super::core::CalibrationError;
use crate::api::error::ApiError;
use crate::api::robots::merged_params;

/// The parameters of the geometry: right and left wheel diameter, track width.
const NAMES: [&str; 3] = ["right_wheel_diameter", "left_wheel_diameter", "track_width"];

/// The geometry the robot runs with, as it reported its parameters.
pub fn geometry_of(params: &ControllerParams) -> Result<Geometry, CalibrationError> {
    let [right, left, track] = NAMES
        .map(|name| controller_index(name).map(|index| f64::from(controller_field(params, index))));
    match (right, left, track) {
        (Some(right), Some(left), Some(track)) => Ok(Geometry {
            right_wheel_diameter_mm: right,
            left_wheel_diameter_mm: left,
            track_width_mm: track,
        }),
        _ => Err(CalibrationError::Robot(format!(
            "the robot's parameters have no {}",
            NAMES.join(", ")
        ))),
    }
}

/// `params` with `geometry` instead of their own, checked against the parameter table (422
/// naming the parameter and its range, as `PUT /api/robots/{name}/params`).
pub fn with_geometry(
    params: &ControllerParams,
    geometry: Geometry,
) -> Result<ControllerParams, ApiError> {
    let values = [
        geometry.right_wheel_diameter_mm,
        geometry.left_wheel_diameter_mm,
        geometry.track_width_mm,
    ];
    let changes: Map<String, Value> = NAMES
        .iter()
        .zip(values)
        .map(|(name, value)| (name.to_string(), json!(value)))
        .collect();
    merged_params(params, changes)
}
