//! The robot's geometry as its controller parameters carry it: the effective diameter of each
//! wheel and the effective track width, which UMBmark measures and corrects.

use serde_json::{Map, Value, json};
use waylink_host::umbmark::Geometry;
use waylink_protocol::ControllerParams;

use crate::api::error::ApiError;
use crate::api::robots::merged_params;

/// The geometry the robot runs with, as it reported its parameters.
pub fn geometry_of(params: &ControllerParams) -> Geometry {
    Geometry {
        right_wheel_diameter_mm: f64::from(params.right_wheel_diameter),
        left_wheel_diameter_mm: f64::from(params.left_wheel_diameter),
        track_width_mm: f64::from(params.track_width),
    }
}

/// `params` with `geometry` instead of their own, checked against the parameter table (422
/// naming the parameter and its range, as `PUT /api/robots/{name}/params`).
pub fn with_geometry(
    params: &ControllerParams,
    geometry: Geometry,
) -> Result<ControllerParams, ApiError> {
    let changes: Map<String, Value> = [
        ("right_wheel_diameter", geometry.right_wheel_diameter_mm),
        ("left_wheel_diameter", geometry.left_wheel_diameter_mm),
        ("track_width", geometry.track_width_mm),
    ]
    .into_iter()
    .map(|(name, value)| (name.to_string(), json!(value)))
    .collect();
    merged_params(params, changes)
}
