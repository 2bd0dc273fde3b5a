//! PNG encoding of an [`Image`] into an in-memory byte vector (8-bit RGB, no IO).

use super::{Image, RenderError};

/// Encodes `img` as an 8-bit RGB PNG.
///
/// Fails on a zero-sized image, on a pixel buffer whose length does not match the
/// dimensions, or if the encoder itself reports an error.
pub(super) fn encode(img: &Image) -> Result<Vec<u8>, RenderError> {
    let (width, height) = (img.width, img.height);
    if width == 0 || height == 0 {
        return Err(RenderError::EmptyImage { width, height });
    }
    let expected = (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(3));
    if expected != Some(img.rgb.len()) {
        return Err(RenderError::BufferSize {
            width,
            height,
            actual: img.rgb.len(),
        });
    }
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&img.rgb)?;
        writer.finish()?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: Vec<u8>) -> (png::OutputInfo, Vec<u8>) {
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().expect("valid PNG header");
        let mut buf = vec![0; reader.output_buffer_size().expect("size fits")];
        let info = reader.next_frame(&mut buf).expect("valid PNG data");
        buf.truncate(info.buffer_size());
        (info, buf)
    }

    #[test]
    fn png_round_trips_size_and_pixels() {
        let (w, h) = (3u32, 2u32);
        let rgb: Vec<u8> = (0..(w * h * 3) as u8).map(|v| v * 11).collect();
        let img = Image {
            width: w,
            height: h,
            rgb: rgb.clone(),
        };
        let (info, pixels) = decode(encode(&img).expect("encodes"));
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        assert_eq!(pixels, rgb);
    }

    #[test]
    fn bad_images_are_errors_not_panics() {
        let empty = Image {
            width: 0,
            height: 5,
            rgb: Vec::new(),
        };
        assert!(matches!(
            encode(&empty),
            Err(RenderError::EmptyImage { .. })
        ));
        let short = Image {
            width: 2,
            height: 2,
            rgb: vec![0; 5],
        };
        let err = encode(&short).expect_err("length mismatch");
        assert!(err.to_string().contains("12"), "{err}");
    }
}
