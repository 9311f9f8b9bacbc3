// femrad — images of a solution: a pinhole-camera view and an orthographic view of one
// surface, each pixel the radiosity B̃ reconstructed from the element basis at the
// exact point seen [TM93, EQ 1], never interpolated between nodes; EXR and PNG files.
// docs/images.md describes the images, their units and the tone mapping.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/radiosity.hpp>
#include <femrad/scene.hpp>

#include <optional>
#include <string>
#include <vector>

namespace femrad {

// Where an image's pixels lie in the scene (an orthographic view's): the centre of pixel
// (x, y) is the world point origin + (x + ½)·step_x + (y + ½)·step_y. write_exr stores
// it as header attributes and read_exr reads it back (docs/images.md).
struct PixelFrame {
    Vec3 origin{0.0};  // the image's top-left corner
    Vec3 step_x{0.0};  // one column to the right
    Vec3 step_y{0.0};  // one row down
};

// An RGB float image: `rgb` holds 3 floats per pixel (R, G, B), row-major, row 0 at the
// top, column 0 at the left; rgb.size() == 3 · width · height. The values are
// radiosity in the scene's units (W/m² or the scene's own), not radiance: a Lambertian
// surface's radiance is B/π.
struct Image {
    int width = 0;
    int height = 0;
    std::vector<float> rgb;
    std::optional<PixelFrame> frame;  // set for an orthographic view

    Image() = default;
    Image(int w, int h)
        : width(w), height(h), rgb(static_cast<size_t>(w) * static_cast<size_t>(h) * 3) {}

    size_t index(int x, int y) const {
        return (static_cast<size_t>(y) * static_cast<size_t>(width) +
                static_cast<size_t>(x)) *
               3;
    }
    float& at(int x, int y, int channel) { return rgb[index(x, y) + channel]; }
    float at(int x, int y, int channel) const { return rgb[index(x, y) + channel]; }
};

// Largest image side the renderers accept (also the largest side of the camera's
// sample grid, pixels × samples per pixel axis), as scene validation's camera limit;
// and the largest supersampling factor.
constexpr int kMaxRenderSide = 16384;
constexpr int kMaxSamplesPerPixelAxis = 16;

// A pinhole view of the mesh from `camera` (camera.width × camera.height pixels,
// vertical field of view camera.fov_y_degrees, square pixels). Each sample takes the
// first front face its ray meets (surfaces are one-sided: back faces are transparent,
// as in the hemicube) and B̃ of that element at the exact barycentric coordinates of
// the hit point; a ray that meets nothing gives 0. With n = samples_per_pixel_axis > 1
// each pixel averages an n × n grid of samples at the centres of its n × n sub-cells.
// `nodes` are the nodal radiosities of `mesh` (Result::nodes). Throws
// InputError("scene", "/camera/<field>", reason) for a camera that defines no view or
// whose side × n is outside [1, kMaxRenderSide], and InputError("image", "", reason)
// for n outside [1, kMaxSamplesPerPixelAxis].
Image render_camera(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                    const Camera& camera, int samples_per_pixel_axis = 1);

// An orthographic view of surface `surface` in its own plane, seen from its front: the
// image's x axis is the unit vector u along a first edge, its y axis (upwards in the
// image) v = n × u, n the surface's front normal. The image spans the bounding box of
// the surface's elements in (u, v): `width` columns, height = max(1, round(width ·
// extent_v / extent_u)) rows. Each pixel is B̃ at the pixel centre (the paper's
// Figure 1, right, for the floor), 0 where the centre lies outside the surface.
// This overload takes u along the first edge of the surface's first element. Throws
// InputError("image", "", reason) for a surface with no elements or a width outside
// [1, kMaxRenderSide].
Image render_surface_orthographic(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                                  int surface, int width);

// The same, with u along the first edge of the scene polygon, vertices[1] −
// vertices[0]: the orientation a reader of the scene file expects.
Image render_surface_orthographic(const Scene& scene, const Mesh& mesh,
                                  const std::vector<NodeResult>& nodes, int surface,
                                  int width);

// The index of the first surface whose name starts with `name` ("floor", "light"), or
// −1 if there is none or `name` is empty.
int find_surface(const Scene& scene, const std::string& name);

// Writes `image` as an OpenEXR file with 32-bit float R, G, B channels, ZIP compression.
// Throws InputError("image", "", "cannot write <path>: <reason>") when the file cannot be
// written or the image is empty.
void write_exr(const std::string& path, const Image& image);

// Reads the R, G, B channels of an OpenEXR file as 32-bit floats (half or float
// channels). Throws InputError("image", "", "cannot read <path>: <reason>").
Image read_exr(const std::string& path);

// Writes an 8-bit sRGB PNG: each value v becomes v · 2^exposure, clamped to [0, 1],
// then encoded with the sRGB transfer function (IEC 61966-2-1) and rounded. NaN maps to
// 0. Throws InputError("image", "", "cannot write <path>: <reason>").
void write_png(const std::string& path, const Image& image, double exposure = 0.0);

// The exposure that maps the 95th percentile of the positive, finite pixel luminances
// Y = 0.2126 R + 0.7152 G + 0.0722 B (Rec. 709) to 0.8: log2(0.8 / Y95), Y95 the
// luminance at rank ⌊0.95 (m − 1)⌋ of the m sorted luminances. 0 when no pixel has a
// positive luminance.
double auto_exposure(const Image& image);

}  // namespace femrad
