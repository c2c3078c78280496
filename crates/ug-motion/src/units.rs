//! Length units of motion files. Internally everything is centimetres.

use std::fmt;
use std::str::FromStr;

/// A length unit a BVH file may be written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Units {
    /// Millimetres.
    Millimeters,
    /// Centimetres (the internal unit).
    Centimeters,
    /// Metres.
    Meters,
    /// Inches.
    Inches,
}

impl Units {
    /// How many centimetres one unit is.
    pub fn to_cm(self) -> f64 {
        match self {
            Units::Millimeters => 0.1,
            Units::Centimeters => 1.0,
            Units::Meters => 100.0,
            Units::Inches => 2.54,
        }
    }

    /// Guesses the unit from the size of a human rest pose (its largest bounding-box side):
    /// under 10 units tall is metres, over 1000 is millimetres, anything else centimetres.
    /// Inches cannot be told from centimetres this way; give them explicitly.
    pub fn detect(rest_extent: f64) -> Units {
        if rest_extent < 10.0 {
            Units::Meters
        } else if rest_extent > 1000.0 {
            Units::Millimeters
        } else {
            Units::Centimeters
        }
    }

    /// The short name (`mm`, `cm`, `m`, `in`).
    pub fn symbol(self) -> &'static str {
        match self {
            Units::Millimeters => "mm",
            Units::Centimeters => "cm",
            Units::Meters => "m",
            Units::Inches => "in",
        }
    }
}

impl fmt::Display for Units {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

impl FromStr for Units {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "mm" | "millimeters" | "millimetres" => Ok(Units::Millimeters),
            "cm" | "centimeters" | "centimetres" => Ok(Units::Centimeters),
            "m" | "meters" | "metres" => Ok(Units::Meters),
            "in" | "inch" | "inches" => Ok(Units::Inches),
            _ => Err(format!("unknown unit '{s}' (use mm, cm, m or in)")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_and_parses() {
        assert_eq!(Units::detect(1.8), Units::Meters);
        assert_eq!(Units::detect(180.0), Units::Centimeters);
        assert_eq!(Units::detect(1800.0), Units::Millimeters);
        for u in [Units::Millimeters, Units::Centimeters, Units::Meters, Units::Inches] {
            assert_eq!(u.symbol().parse::<Units>(), Ok(u));
        }
        assert!("furlong".parse::<Units>().is_err());
    }
}
