//! Pictures for people: frames written as PNG, upscaled for viewing.
use crate::error::{Error, Result};
use crate::system::ImageSpec;
use std::path::Path;

/// Converts a channel-first frame to an upscaled interleaved image buffer
/// (grey for one channel, RGB for three).
pub fn upscale_hwc(frame: &[u8], img: ImageSpec, scale: usize) -> Vec<u8> {
    let (c, h, w) = (img.channels, img.height, img.width);
    let plane = h * w;
    let mut out = Vec::with_capacity(frame.len() * scale * scale);
    for y in 0..h * scale {
        for x in 0..w * scale {
            let p = (y / scale) * w + x / scale;
            for ch in 0..c {
                out.push(frame[ch * plane + p]);
            }
        }
    }
    out
}

/// Writes a channel-first frame as a PNG, each pixel a `scale` x `scale`
/// block; atomically (temp file + rename).
pub fn save_frame_png(path: &Path, frame: &[u8], img: ImageSpec, scale: usize) -> Result<()> {
    if scale == 0 || scale > 64 {
        return Err(Error::invalid(
            "--scale",
            format!("{scale} is not in 1..=64"),
        ));
    }
    let buf = upscale_hwc(frame, img, scale);
    let (w, h) = ((img.width * scale) as u32, (img.height * scale) as u32);
    let color = if img.channels == 1 {
        image::ColorType::L8
    } else {
        image::ColorType::Rgb8
    };
    let mut png = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut png),
        &buf,
        w,
        h,
        color,
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid("image", e.to_string()))?;
    crate::data::store::write_atomically(path, |f| {
        use std::io::Write;
        f.write_all(&png)
    })
}
