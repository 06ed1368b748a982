//! Colours and sizes of the pictures, in one place.

use nashformer_scene::ObjectType;
use plotters::style::RGBColor;

pub const BACKGROUND: RGBColor = RGBColor(252, 252, 250);
pub const GRID: RGBColor = RGBColor(236, 236, 233);
pub const LANE: RGBColor = RGBColor(184, 192, 204);
pub const ROAD_EDGE: RGBColor = RGBColor(70, 70, 70);
pub const LINE_WHITE: RGBColor = RGBColor(150, 150, 150);
pub const LINE_YELLOW: RGBColor = RGBColor(214, 164, 20);
pub const CROSSWALK: RGBColor = RGBColor(226, 226, 226);
pub const CROSSWALK_EDGE: RGBColor = RGBColor(170, 170, 170);
pub const SPEED_BUMP: RGBColor = RGBColor(240, 214, 160);
pub const DRIVEWAY: RGBColor = RGBColor(238, 238, 236);
pub const STOP_SIGN: RGBColor = RGBColor(200, 30, 30);
pub const TEXT: RGBColor = RGBColor(30, 30, 30);
pub const OUTLINE: RGBColor = RGBColor(20, 20, 20);
pub const SDC: RGBColor = RGBColor(120, 60, 160);

/// The two target agents.
pub const TARGETS: [RGBColor; 2] = [RGBColor(214, 39, 40), RGBColor(31, 119, 180)];

/// Context agents by type.
pub fn agent_color(object_type: ObjectType) -> RGBColor {
    match object_type {
        ObjectType::Vehicle => RGBColor(120, 134, 150),
        ObjectType::Pedestrian => RGBColor(88, 160, 72),
        ObjectType::Cyclist => RGBColor(230, 140, 40),
        ObjectType::Other | ObjectType::Unset => RGBColor(160, 160, 160),
    }
}

/// Signal state code to a light colour (red, yellow, green, or grey when unknown).
pub fn signal_color(state: i32) -> RGBColor {
    match state {
        1 | 4 | 7 => RGBColor(220, 40, 40),
        2 | 5 | 8 => RGBColor(240, 190, 30),
        3 | 6 => RGBColor(40, 170, 70),
        _ => RGBColor(150, 150, 150),
    }
}

/// Road-line types drawn dashed: broken single white (1), broken single yellow (4),
/// broken double yellow (5), passing double yellow (8).
pub fn is_broken_line(line_type: i32) -> bool {
    matches!(line_type, 1 | 4 | 5 | 8)
}

/// Road-line types drawn yellow (4 to 8).
pub fn is_yellow_line(line_type: i32) -> bool {
    (4..=8).contains(&line_type)
}

/// `color` blended towards white by `amount` (0 = unchanged, 1 = white).
pub fn lighten(color: RGBColor, amount: f64) -> RGBColor {
    let mix = |c: u8| (f64::from(c) + (255.0 - f64::from(c)) * amount).round() as u8;
    RGBColor(mix(color.0), mix(color.1), mix(color.2))
}
