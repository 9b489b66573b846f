//! The true calibration of the rendered cameras as the perception crate's calibration
//! TOML (`calibration.toml` of a render pass; the closed loop's starting calibration).

use scenes::Bed;

use crate::io::ground_truth::rows4;
use crate::scenario::Scenario;

/// The perception crate's calibration file with the true values.
#[must_use]
pub fn calibration_toml(scenario: &Scenario, bed: &Bed) -> String {
    let k = scenario.cameras.intrinsics().matrix();
    let mut s = String::from(
        "# True calibration of the rendered cameras (harvest-twin render).\n# Rig frame = ground frame: z = 0 on the nominal ground, x along travel, y across (left +).\n\n",
    );
    let rig = &bed.enclosure.rig;
    let ys: Vec<f32> = rig.cameras.iter().map(|c| c.position_m.y).collect();
    let baseline = ys.iter().copied().fold(f32::MIN, f32::max) - ys.iter().copied().fold(f32::MAX, f32::min);
    s.push_str(&format!("[rig]\nbar_height_m = {}\nbaseline_m = {}\n\n", rig.bar_height_m, baseline));
    for c in &rig.cameras {
        let m = rows4(&c.rig_from_camera());
        s.push_str("[[camera]]\n");
        s.push_str(&format!("name = \"{}\"\nwidth = {}\nheight = {}\n", c.name, scenario.cameras.width, scenario.cameras.height));
        s.push_str(&format!("k = [{}]\n", k.iter().map(|r| format!("[{}, {}, {}]", r[0], r[1], r[2])).collect::<Vec<_>>().join(", ")));
        let d = scenario.cameras.distortion;
        s.push_str(&format!("distortion = [{}, {}, {}, {}, {}]\n", d[0], d[1], d[2], d[3], d[4]));
        s.push_str(&format!(
            "rig_from_camera = [{}]\n\n",
            m.iter().map(|r| format!("[{}, {}, {}, {}]", r[0], r[1], r[2], r[3])).collect::<Vec<_>>().join(", ")
        ));
    }
    s
}
