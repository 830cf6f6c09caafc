//! Border extrapolation shared by the filters (the same rules in `shaders/*.wgsl`).

/// How pixels outside the image are made up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Border {
    /// `gfedcb|abcdefgh|gfedcba` — OpenCV's `BORDER_REFLECT_101`, its default.
    #[default]
    #[cfg_attr(feature = "clap", value(name = "reflect101"))]
    Reflect101,
    /// `aaaaaa|abcdefgh|hhhhhhh` — OpenCV's `BORDER_REPLICATE` (Canny's Sobel uses it).
    Replicate,
}

impl Border {
    /// The shader's code for this border (0 = reflect-101, 1 = replicate).
    pub const fn code(self) -> u32 {
        match self {
            Border::Reflect101 => 0,
            Border::Replicate => 1,
        }
    }

    /// Maps a coordinate `i` (possibly outside `0..len`) into `0..len`; `len >= 1`.
    /// Reflection repeats for offsets longer than the image, as OpenCV's `borderInterpolate`.
    #[inline]
    pub fn index(self, i: i64, len: usize) -> usize {
        let n = len as i64;
        if (0..n).contains(&i) {
            return i as usize;
        }
        match self {
            Border::Replicate => i.clamp(0, n - 1) as usize,
            Border::Reflect101 => {
                if n == 1 {
                    return 0;
                }
                let mut i = i;
                loop {
                    if i < 0 {
                        i = -i;
                    } else if i >= n {
                        i = 2 * (n - 1) - i;
                    } else {
                        return i as usize;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect101_and_replicate() {
        let r: Vec<usize> = (-3..8).map(|i| Border::Reflect101.index(i, 5)).collect();
        assert_eq!(r, [3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
        let c: Vec<usize> = (-2..7).map(|i| Border::Replicate.index(i, 5)).collect();
        assert_eq!(c, [0, 0, 0, 1, 2, 3, 4, 4, 4]);
        assert_eq!(Border::Reflect101.index(-7, 3), 1);
        assert_eq!(Border::Reflect101.index(5, 1), 0);
    }
}
