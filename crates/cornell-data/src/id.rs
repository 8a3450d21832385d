use std::fmt;
use std::str::FromStr;

/// A Cornell image id: the number `NNNN` in `pcdNNNNr.png` (0100–0949 and 1000–1034 in the
/// release). Displayed as `pcdNNNN`; parsed from `pcdNNNN`, `NNNN` or `NNN`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ImageId(pub u32);

impl fmt::Display for ImageId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "pcd{:04}", self.0)
    }
}

impl FromStr for ImageId {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let digits = s.strip_prefix("pcd").unwrap_or(s);
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!(
                "`{s}` is not an image id (expected pcdNNNN or NNNN)"
            ));
        }
        digits
            .parse()
            .map(ImageId)
            .map_err(|_| format!("`{s}` is out of range for an image id"))
    }
}

impl ImageId {
    /// The release folder this id lives in: `01` for 0100–0199, …, `10` for 1000–1034.
    pub fn release_folder(self) -> String {
        format!("{:02}", self.0 / 100)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_display() {
        assert_eq!("pcd0100".parse::<ImageId>().unwrap(), ImageId(100));
        assert_eq!("0100".parse::<ImageId>().unwrap(), ImageId(100));
        assert_eq!("1034".parse::<ImageId>().unwrap().to_string(), "pcd1034");
        assert!("pcd".parse::<ImageId>().is_err());
        assert!("pcd01a0".parse::<ImageId>().is_err());
        assert_eq!(ImageId(945).release_folder(), "09");
        assert_eq!(ImageId(1000).release_folder(), "10");
    }
}
