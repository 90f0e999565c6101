"""Image files through the one reader (model.images.read_image): converted
by the range their samples really have, or refused with the reason."""

import numpy as np
import pytest
import skimage.data
from PIL import Image

from brfcore.cli import main
from brfcore.model.images import ImageError, load_image, read_image, to_grey


@pytest.fixture(scope="module")
def astronaut():
    return skimage.data.astronaut()


def test_a_16_bit_png_is_the_8_bit_picture(tmp_path, camera):
    """to_grey used to divide by 255: 99.6 % white."""
    Image.fromarray(camera.astype(np.uint16) * 257).save(tmp_path / "c16.png")
    assert Image.open(tmp_path / "c16.png").mode.startswith("I")
    assert np.array_equal(read_image(tmp_path / "c16.png"), camera)


def test_16_bit_rgb_is_the_8_bit_picture(tmp_path, astronaut):
    import tifffile
    tifffile.imwrite(tmp_path / "rgb16.tif", astronaut.astype(np.uint16) * 257)
    diff = read_image(tmp_path / "rgb16.tif").astype(int) - to_grey(astronaut)
    assert np.abs(diff).max() <= 1


def test_signed_samples_are_not_clipped(tmp_path):
    """An int16 TIFF by the range of its type: its negative half used to be 0."""
    import tifffile
    ramp = np.linspace(-32768, 32767, 256).round().astype(np.int16)[None, :].repeat(4, 0)
    tifffile.imwrite(tmp_path / "i16.tif", ramp)
    grey = read_image(tmp_path / "i16.tif")
    assert grey[0].tolist() == list(range(256))


def test_a_cmyk_jpeg_is_converted(tmp_path, astronaut):
    """Its four channels used to be read as RGB(A): the picture came out dark."""
    Image.fromarray(astronaut).convert("CMYK").save(tmp_path / "cmyk.jpg", quality=95)
    Image.fromarray(astronaut).save(tmp_path / "rgb.jpg", quality=95)
    cmyk, rgb = read_image(tmp_path / "cmyk.jpg"), read_image(tmp_path / "rgb.jpg")
    assert np.abs(cmyk.astype(int) - rgb).mean() < 3


def test_palette_and_grey_alpha(tmp_path, astronaut):
    Image.fromarray(astronaut).convert("LA").save(tmp_path / "la.png")
    Image.fromarray(astronaut).convert("P").save(tmp_path / "p.png")
    grey = np.asarray(Image.fromarray(astronaut).convert("L"))
    assert np.array_equal(read_image(tmp_path / "la.png"), grey)
    assert read_image(tmp_path / "p.png").shape == grey.shape


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_bytes(b""), "the file is empty"),
    (lambda p: p.write_text("x,y\n1,2\n"), "not an image file"),
    (lambda p: _pages(p, 5), "a file of 5 pages"),
    (lambda p: _float(p, 3.0), "float samples 0..3: allowed 0..1"),
    (lambda p: p.write_bytes(_png_head()), "a damaged or unsupported"),
])
def test_what_cannot_be_converted_is_refused(tmp_path, capsys, make, message):
    path = tmp_path / "image.tif"
    make(path)
    with pytest.raises(ImageError, match=message):
        read_image(path)
    assert main(["extract", str(path), "-o", str(tmp_path / "v.npy")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and str(path) in err[0], err


def _pages(path, n):
    """A multi-page TIFF: it used to be read as an n x 40 'colour' image."""
    import tifffile
    tifffile.imwrite(path, np.zeros((n, 40, 40), np.uint8))


def _float(path, peak):
    import tifffile
    tifffile.imwrite(path, np.linspace(0, peak, 64, dtype=np.float32).reshape(8, 8))


def _png_head():
    import io
    buffer = io.BytesIO()
    Image.fromarray(np.zeros((64, 64), np.uint16)).save(buffer, format="PNG")
    return buffer.getvalue()[:60]


def test_a_path_that_exists_is_a_path(tmp_path, monkeypatch, camera):
    """A local file named `camera` is read, not the bundled image of that name."""
    monkeypatch.chdir(tmp_path)
    mine = np.full((20, 30), 77, np.uint8)
    Image.fromarray(mine).save("camera", format="PNG")
    assert np.array_equal(load_image("camera"), mine)
    assert np.array_equal(load_image("coins"), skimage.data.coins())
    with pytest.raises(OSError, match="no such file, and no bundled image"):
        load_image("cameraa")
