//! Image and pixel types shared by the CPU reference and the GPU crate.

use crate::error::{Error, Result};
use std::fmt::Debug;

/// The largest width or height, in pixels, that any kernel accepts.
///
/// Chosen so that `width * height` fits easily in `u32` arithmetic on every backend
/// and a row count fits a single dispatch dimension (65,535 workgroups).
pub const MAX_SIDE: u32 = 32_768;

/// The scalar formats an [`Image`] can hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// 8-bit unsigned (grey levels 0..=255).
    U8,
    /// 16-bit signed (gradients, disparities).
    I16,
    /// 16-bit unsigned.
    U16,
    /// 32-bit signed.
    I32,
    /// 32-bit unsigned (accumulators, squared distances).
    U32,
    /// 8-bit R, G, B (one pixel per 32-bit word on the GPU: `0x00BBGGRR`).
    Rgb8,
}

impl PixelFormat {
    /// Bits per pixel.
    pub const fn bits(self) -> u32 {
        match self {
            PixelFormat::U8 => 8,
            PixelFormat::I16 | PixelFormat::U16 => 16,
            PixelFormat::I32 | PixelFormat::U32 | PixelFormat::Rgb8 => 32,
        }
    }

    /// Pixels packed in one 32-bit word of a GPU buffer (4, 2 or 1).
    pub const fn per_word(self) -> u32 {
        32 / self.bits()
    }

    /// Words per row of a GPU buffer for an image `width` pixels wide: rows start on a word.
    pub const fn stride_words(self, width: u32) -> u32 {
        width.div_ceil(self.per_word())
    }
}

/// A pixel scalar that an [`Image`] can hold.
pub trait Pixel: Copy + Default + Debug + PartialEq + Send + Sync + 'static {
    /// The matching [`PixelFormat`].
    const FORMAT: PixelFormat;
    /// The pixel's bits, zero-extended to 32 (two's complement for signed types).
    fn to_bits(self) -> u32;
    /// The inverse of [`Pixel::to_bits`], reading the low [`PixelFormat::bits`] bits.
    fn from_bits(bits: u32) -> Self;
}

macro_rules! pixel {
    ($t:ty, $f:ident, $u:ty) => {
        impl Pixel for $t {
            const FORMAT: PixelFormat = PixelFormat::$f;
            #[inline]
            fn to_bits(self) -> u32 {
                self as $u as u32
            }
            #[inline]
            fn from_bits(bits: u32) -> Self {
                bits as $u as $t
            }
        }
    };
}
pixel!(u8, U8, u8);
pixel!(i16, I16, u16);
pixel!(u16, U16, u16);
pixel!(i32, I32, u32);
pixel!(u32, U32, u32);

/// An RGB pixel, 8 bits a channel, in R, G, B order.
impl Pixel for [u8; 3] {
    const FORMAT: PixelFormat = PixelFormat::Rgb8;
    #[inline]
    fn to_bits(self) -> u32 {
        u32::from_le_bytes([self[0], self[1], self[2], 0])
    }
    #[inline]
    fn from_bits(bits: u32) -> Self {
        let b = bits.to_le_bytes();
        [b[0], b[1], b[2]]
    }
}

/// An RGB image (R, G, B order, 8 bits a channel).
pub type RgbImage = Image<[u8; 3]>;

/// A single-channel image, row-major and tightly packed (`data[y * width + x]`).
///
/// An image may be empty (zero width or height); kernels reject empty images with
/// [`Error::InvalidInput`].
#[derive(Clone, PartialEq, Eq)]
pub struct Image<T> {
    width: u32,
    height: u32,
    data: Vec<T>,
}

impl<T: Pixel> Debug for Image<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Image<{:?}>({}x{})", T::FORMAT, self.width, self.height)
    }
}

fn checked_len(width: u32, height: u32) -> Result<usize> {
    for (arg, v) in [("width", width), ("height", height)] {
        if v > MAX_SIDE {
            return Err(Error::TooLarge {
                what: if arg == "width" {
                    "image width (px)"
                } else {
                    "image height (px)"
                },
                size: v as u64,
                limit: MAX_SIDE as u64,
            });
        }
    }
    Ok(width as usize * height as usize)
}

impl<T: Pixel> Image<T> {
    /// A `width` x `height` image filled with `T::default()` (zero).
    ///
    /// Errors with [`Error::TooLarge`] if a side exceeds [`MAX_SIDE`].
    pub fn new(width: u32, height: u32) -> Result<Self> {
        Self::filled(width, height, T::default())
    }

    /// A `width` x `height` image filled with `value`.
    pub fn filled(width: u32, height: u32, value: T) -> Result<Self> {
        let len = checked_len(width, height)?;
        Ok(Image {
            width,
            height,
            data: vec![value; len],
        })
    }

    /// Wraps row-major pixel data; `data.len()` must equal `width * height`.
    pub fn from_vec(width: u32, height: u32, data: Vec<T>) -> Result<Self> {
        let len = checked_len(width, height)?;
        if data.len() != len {
            return Err(Error::invalid(
                "data",
                format!(
                    "{} pixels given for a {width}x{height} image ({len} needed)",
                    data.len()
                ),
            ));
        }
        Ok(Image {
            width,
            height,
            data,
        })
    }

    /// An image whose pixel (x, y) is `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> T) -> Result<Self> {
        let len = checked_len(width, height)?;
        let mut data = Vec::with_capacity(len);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Ok(Image {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// `(width, height)` in pixels.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// True when the image has no pixel.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// All pixels, row-major.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// All pixels, row-major, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Consumes the image, returning its row-major pixels.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// Row `y` (panics if `y >= height`, like slice indexing).
    pub fn row(&self, y: u32) -> &[T] {
        let w = self.width as usize;
        &self.data[y as usize * w..(y as usize + 1) * w]
    }

    /// Row `y`, mutable (panics if `y >= height`).
    pub fn row_mut(&mut self, y: u32) -> &mut [T] {
        let w = self.width as usize;
        &mut self.data[y as usize * w..(y as usize + 1) * w]
    }

    /// The pixel at (x, y), or `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<T> {
        (x < self.width && y < self.height)
            .then(|| self.data[y as usize * self.width as usize + x as usize])
    }

    /// Sets the pixel at (x, y); returns false (and changes nothing) outside the image.
    pub fn set(&mut self, x: u32, y: u32, value: T) -> bool {
        if x < self.width && y < self.height {
            self.data[y as usize * self.width as usize + x as usize] = value;
            true
        } else {
            false
        }
    }

    /// Draws the outline of the box `(x0, y0, x1, y1)` (pixels, `x1` and `y1` exclusive) in
    /// `value`, clipped to the image; an empty box draws nothing.
    pub fn draw_rect(&mut self, bbox: (u32, u32, u32, u32), value: T) {
        let (x0, y0, x1, y1) = bbox;
        if x1 <= x0 || y1 <= y0 {
            return;
        }
        let (x0, y0, x1, y1) = (x0 as i64, y0 as i64, x1 as i64 - 1, y1 as i64 - 1);
        for (a, b) in [
            ((x0, y0), (x1, y0)),
            ((x1, y0), (x1, y1)),
            ((x1, y1), (x0, y1)),
            ((x0, y1), (x0, y0)),
        ] {
            self.draw_line(a, b, value);
        }
    }

    /// Draws the segment from `p0` to `p1` (pixel coordinates, may lie outside the image:
    /// what falls outside is clipped) with Bresenham's algorithm, for overlays.
    pub fn draw_line(&mut self, p0: (i64, i64), p1: (i64, i64), value: T) {
        let (dx, dy) = ((p1.0 - p0.0).abs(), -(p1.1 - p0.1).abs());
        let (sx, sy) = ((p1.0 - p0.0).signum(), (p1.1 - p0.1).signum());
        let (mut x, mut y, mut err) = (p0.0, p0.1, dx + dy);
        loop {
            if x >= 0 && y >= 0 && x <= u32::MAX as i64 && y <= u32::MAX as i64 {
                self.set(x as u32, y as u32, value);
            }
            if (x, y) == p1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// Index of the first pixel where `self` and `other` differ, as (x, y, self's, other's);
    /// `None` when equal. Images of different sizes differ at (0, 0) by convention.
    pub fn first_difference(&self, other: &Image<T>) -> Option<(u32, u32, T, T)> {
        if self.dimensions() != other.dimensions() {
            return Some((
                0,
                0,
                self.data.first().copied().unwrap_or_default(),
                other.data.first().copied().unwrap_or_default(),
            ));
        }
        let i = self
            .data
            .iter()
            .zip(&other.data)
            .position(|(a, b)| a != b)?;
        let w = self.width.max(1) as usize;
        Some(((i % w) as u32, (i / w) as u32, self.data[i], other.data[i]))
    }
}

impl From<&image::GrayImage> for Image<u8> {
    fn from(img: &image::GrayImage) -> Self {
        Image {
            width: img.width(),
            height: img.height(),
            data: img.as_raw().clone(),
        }
    }
}

impl From<&Image<u8>> for image::GrayImage {
    fn from(img: &Image<u8>) -> Self {
        image::GrayImage::from_raw(img.width, img.height, img.data.clone())
            .expect("Image<u8> always holds width*height pixels")
    }
}

impl From<&image::ImageBuffer<image::Luma<u16>, Vec<u16>>> for Image<u16> {
    fn from(img: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>) -> Self {
        Image {
            width: img.width(),
            height: img.height(),
            data: img.as_raw().clone(),
        }
    }
}

impl From<&Image<u16>> for image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
    fn from(img: &Image<u16>) -> Self {
        image::ImageBuffer::from_raw(img.width, img.height, img.data.clone())
            .expect("Image<u16> always holds width*height pixels")
    }
}

impl From<&image::RgbImage> for Image<[u8; 3]> {
    fn from(img: &image::RgbImage) -> Self {
        Image {
            width: img.width(),
            height: img.height(),
            data: img.pixels().map(|p| p.0).collect(),
        }
    }
}

impl From<&Image<[u8; 3]>> for image::RgbImage {
    fn from(img: &Image<[u8; 3]>) -> Self {
        image::RgbImage::from_raw(
            img.width,
            img.height,
            img.data.iter().flat_map(|p| *p).collect(),
        )
        .expect("Image<[u8; 3]> always holds width*height pixels")
    }
}

impl Image<[u8; 3]> {
    /// Reads a PNG, JPEG or PNM file as RGB (grey files are expanded).
    pub fn open_rgb(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let img = image::open(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
        Ok(Image::from(&img.to_rgb8()))
    }

    /// Writes the image; the format follows the extension (PNG recommended). The file is
    /// replaced atomically ([`write_atomic`]): a reader never sees a partial image.
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<()> {
        let path = path.as_ref();
        save_encoded(
            &image::DynamicImage::ImageRgb8(image::RgbImage::from(self)),
            path,
        )
    }
}

impl Image<u8> {
    /// Converts any decoded image to luma (8 bit) with `image`'s Rec. 709 weights.
    ///
    /// Note: this is only for loading files; the bit-exact BT.601 conversion used by kernels
    /// lives in the colour family.
    pub fn from_dynamic(img: &image::DynamicImage) -> Self {
        Image::from(&img.to_luma8())
    }

    /// Reads a PNG, JPEG or PNM file and converts it to luma.
    pub fn open(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let img = image::open(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
        Ok(Self::from_dynamic(&img))
    }

    /// Writes the image as a file whose format follows the extension (PNG recommended),
    /// replaced atomically ([`write_atomic`]).
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<()> {
        let path = path.as_ref();
        save_encoded(
            &image::DynamicImage::ImageLuma8(image::GrayImage::from(self)),
            path,
        )
    }
}

/// Encodes `img` in the format `path`'s extension names and writes it with [`write_atomic`].
fn save_encoded(img: &image::DynamicImage, path: &std::path::Path) -> Result<()> {
    let bad = |e: String| Error::Io(format!("{}: {e}", path.display()));
    let format = image::ImageFormat::from_path(path).map_err(|e| bad(e.to_string()))?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, format)
        .map_err(|e| bad(e.to_string()))?;
    write_atomic(path, bytes.get_ref())
}

/// Writes `bytes` to `path` so that `path` holds either its previous content or all of
/// `bytes`, never a part: the bytes go to a temporary file beside it (`.NAME.PID.N.tmp`),
/// are flushed to disk, and the temporary file is renamed over `path` (atomic on POSIX file
/// systems and on NTFS). On any error the temporary file is removed and `path` is as it was.
/// An interrupted process can leave a temporary file behind, never a truncated `path`.
pub fn write_atomic(path: impl AsRef<std::path::Path>, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static SERIAL: AtomicU64 = AtomicU64::new(0);
    let path = path.as_ref();
    let bad = |e: std::io::Error| Error::Io(format!("{}: {e}", path.display()));
    let name = path
        .file_name()
        .ok_or_else(|| Error::invalid("path", format!("{} names no file", path.display())))?;
    let tmp = path.with_file_name(format!(
        ".{}.{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id(),
        SERIAL.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(bad(e));
    }
    Ok(())
}

/// Rejects `arg` when its `size` (width, height) differs from the `size` of `reference_arg`:
/// the one size check of every kernel that takes two images, on both sides. The error names
/// `arg` and gives both sizes.
pub fn ensure_same_size(
    arg: &'static str,
    size: (u32, u32),
    reference_arg: &str,
    reference: (u32, u32),
) -> Result<()> {
    if size != reference {
        return Err(Error::invalid(
            arg,
            format!(
                "is {}x{}, {reference_arg} is {}x{}: they must have one size",
                size.0, size.1, reference.0, reference.1
            ),
        ));
    }
    Ok(())
}

/// Rejects empty images: the common first check of every kernel.
pub fn ensure_not_empty<T: Pixel>(arg: &'static str, img: &Image<T>) -> Result<()> {
    if img.is_empty() {
        return Err(Error::invalid(
            arg,
            format!("image is empty ({}x{})", img.width(), img.height()),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_check_names_the_argument_and_both_sizes() {
        assert!(ensure_same_size("b", (4, 3), "a", (4, 3)).is_ok());
        let e = ensure_same_size("b", (5, 3), "a", (4, 3)).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { arg: "b", .. }), "{e:?}");
        let t = e.to_string();
        assert!(t.contains("5x3") && t.contains("a is 4x3"), "{t}");
    }

    #[test]
    fn draw_line_covers_both_ends_and_clips() {
        let mut img = Image::<u8>::new(10, 6).unwrap();
        img.draw_line((1, 1), (8, 4), 9);
        assert_eq!(img.get(1, 1), Some(9));
        assert_eq!(img.get(8, 4), Some(9));
        // One pixel a column along the x-major line.
        assert_eq!(img.as_slice().iter().filter(|&&v| v == 9).count(), 8);
        let mut c = Image::<u8>::new(4, 4).unwrap();
        c.draw_line((-5, -5), (10, 10), 1);
        assert_eq!(c.as_slice().iter().filter(|&&v| v == 1).count(), 4);
    }

    #[test]
    fn write_atomic_replaces_whole_files_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("vv-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("tables.csv");
        write_atomic(&path, b"old").unwrap();
        write_atomic(&path, b"new and longer").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new and longer");
        // A failed write (the target is a directory) leaves the target and no temporary.
        let sub = dir.join("sub");
        std::fs::create_dir_all(sub.join("x")).unwrap();
        assert!(matches!(write_atomic(&sub, b"y"), Err(Error::Io(_))));
        assert!(sub.join("x").is_dir());
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
        assert!(matches!(
            write_atomic("/", b"z"),
            Err(Error::InvalidInput { arg: "path", .. })
        ));
        // An image saved over a file replaces it whole.
        let png = dir.join("a.png");
        Image::<u8>::filled(3, 2, 7).unwrap().save(&png).unwrap();
        Image::<u8>::filled(5, 4, 9).unwrap().save(&png).unwrap();
        assert_eq!(
            Image::<u8>::open(&png).unwrap(),
            Image::filled(5, 4, 9).unwrap()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bits_round_trip() {
        assert_eq!(i16::from_bits((-5i16).to_bits()), -5);
        assert_eq!((-1i16).to_bits(), 0xffff);
        assert_eq!(u8::from_bits(0x1ff), 0xff);
    }

    #[test]
    fn from_vec_checks_length() {
        assert!(Image::<u8>::from_vec(3, 2, vec![0; 5]).is_err());
        assert!(Image::<u8>::from_vec(3, 2, vec![0; 6]).is_ok());
        assert!(matches!(
            Image::<u8>::new(MAX_SIDE + 1, 1),
            Err(Error::TooLarge { .. })
        ));
    }

    #[test]
    fn first_difference_reports_position() {
        let a = Image::<u8>::from_fn(5, 3, |x, y| (x + y) as u8).unwrap();
        let mut b = a.clone();
        assert_eq!(a.first_difference(&b), None);
        b.set(3, 2, 99);
        assert_eq!(a.first_difference(&b), Some((3, 2, 5, 99)));
    }

    #[test]
    fn gray_image_round_trip() {
        let a = Image::<u8>::from_fn(7, 4, |x, y| (x * 31 + y) as u8).unwrap();
        let g = image::GrayImage::from(&a);
        assert_eq!(Image::from(&g), a);
    }
}
