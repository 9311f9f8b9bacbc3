// femrad — triangulation of one simple polygon by ear clipping (the uniform mesher's
// coarse triangles, mesher.cpp).
//
// Ear clipping [Meisters 1975, "Polygons have ears"]: a vertex b with neighbours a, c is
// an ear when the triangle (a, b, c) turns left and holds no other vertex of the
// remaining polygon; cutting it off leaves a simple polygon with one vertex fewer. The
// mesher takes, of all ears, the one with the largest minimum angle (ties: the lowest
// vertex index), which keeps the coarse triangles of a convex polygon from becoming
// slivers.
//
// Scanning every vertex for the best ear and testing each against every vertex costs
// O(n³) (a 2,000-vertex polygon took a minute). The same ears are found here in about
// O(n log n) for ordinary polygons:
// - Candidates (vertices that turn left) wait in a priority queue keyed by (cosine of
//   the smallest angle, vertex position), the order in which the scan chose them.
// - A candidate is tested for emptiness only when it reaches the front of the queue,
//   against the vertices a uniform grid returns for the box of the triangle enlarged by
//   the test's tolerance (the vertices of the three offset edge lines).
// - A candidate that holds a vertex v cannot become an ear while v remains and its own
//   neighbours stay: it is filed under v and queued again when v is cut off; a vertex
//   whose neighbour changes is evaluated anew.
// So the first candidate at the front that is empty is the best ear of the scan, and
// the triangles are the ones the scan produced, in the same order. The worst case
// (every candidate blocked by vertices that stay, triangles spanning the grid) is
// O(n²) grid work.
#include <femrad/mesher.hpp>

#include <femrad/error.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <queue>
#include <utility>
#include <vector>

namespace femrad {
namespace {

// Relative tolerance for "collinear with both neighbours": |sin| of the turning angle
// (the same as mesher.cpp's).
constexpr double kCollinearSine = 1e-10;

struct Vec2 {
    double x, y;
};

double cross2(const Vec2& o, const Vec2& a, const Vec2& b) {
    return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}

double min_angle_cos(const Vec2& a, const Vec2& b, const Vec2& c) {
    // The largest cosine of the three angles (the smallest angle's cosine).
    auto cosine = [](const Vec2& o, const Vec2& p, const Vec2& q) {
        const double ux = p.x - o.x, uy = p.y - o.y, vx = q.x - o.x, vy = q.y - o.y;
        return (ux * vx + uy * vy) / std::sqrt((ux * ux + uy * uy) * (vx * vx + vy * vy));
    };
    return std::max({cosine(a, b, c), cosine(b, c, a), cosine(c, a, b)});
}

// Is p inside or on the boundary of the counter-clockwise triangle (a, b, c)?
bool in_triangle(const Vec2& p, const Vec2& a, const Vec2& b, const Vec2& c, double eps) {
    return cross2(a, b, p) >= -eps && cross2(b, c, p) >= -eps && cross2(c, a, p) >= -eps;
}

// The point where the lines cross2(o1, d1, p) = −eps and cross2(o2, d2, p) = −eps meet:
// a corner of the region in_triangle accepts. cross2(o, d, p) = (d − o) × (p − o) is
// linear in p: n·p = n·o − eps with n = (−(d − o).y, (d − o).x).
Vec2 offset_corner(const Vec2& o1, const Vec2& d1, const Vec2& o2, const Vec2& d2,
                   double eps) {
    const double n1x = -(d1.y - o1.y), n1y = d1.x - o1.x;
    const double n2x = -(d2.y - o2.y), n2y = d2.x - o2.x;
    const double r1 = n1x * o1.x + n1y * o1.y - eps, r2 = n2x * o2.x + n2y * o2.y - eps;
    const double det = n1x * n2y - n1y * n2x;
    return {(r1 * n2y - r2 * n1y) / det, (n1x * r2 - n2x * r1) / det};
}

// The vertices of the polygon, bucketed in a uniform grid over their bounding box.
class Grid {
  public:
    Grid(const std::vector<Vec2>& q, const std::vector<int>& ring) {
        lo_ = hi_ = q[ring[0]];
        for (int v : ring) {
            lo_.x = std::min(lo_.x, q[v].x);
            lo_.y = std::min(lo_.y, q[v].y);
            hi_.x = std::max(hi_.x, q[v].x);
            hi_.y = std::max(hi_.y, q[v].y);
        }
        // About two vertices per cell.
        side_ = std::max(1, static_cast<int>(std::sqrt(ring.size() / 2.0)));
        const double w = hi_.x - lo_.x, h = hi_.y - lo_.y;
        inv_w_ = w > 0.0 ? side_ / w : 0.0;
        inv_h_ = h > 0.0 ? side_ / h : 0.0;
        cells_.resize(static_cast<size_t>(side_) * side_);
        for (size_t k = 0; k < ring.size(); ++k)
            cells_[cell(column(q[ring[k]].x), row(q[ring[k]].y))].push_back(
                static_cast<int>(k));
    }

    // Calls f(position) for every position whose vertex may lie in [a, b] (a box).
    template <typename F>
    bool any_in(Vec2 a, Vec2 b, F&& f) const {
        const int c0 = column(a.x), c1 = column(b.x), r0 = row(a.y), r1 = row(b.y);
        for (int r = r0; r <= r1; ++r)
            for (int c = c0; c <= c1; ++c)
                for (int k : cells_[cell(c, r)])
                    if (f(k))
                        return true;
        return false;
    }

  private:
    int column(double x) const { return clamp_index((x - lo_.x) * inv_w_); }
    int row(double y) const { return clamp_index((y - lo_.y) * inv_h_); }
    int clamp_index(double t) const {
        // NaN and ±inf (an unbounded box) clamp to the grid's edges.
        if (!(t > 0.0))
            return 0;
        return t >= side_ ? side_ - 1 : static_cast<int>(t);
    }
    size_t cell(int c, int r) const { return static_cast<size_t>(r) * side_ + c; }

    Vec2 lo_{}, hi_{};
    int side_ = 1;
    double inv_w_ = 0.0, inv_h_ = 0.0;
    std::vector<std::vector<int>> cells_;
};

}  // namespace

std::vector<std::array<int, 3>> triangulate_polygon(const std::vector<Vec3>& vertices,
                                                    const Vec3& normal) {
    // Project onto the polygon's plane, counter-clockwise about the normal.
    const Vec3 n = glm::normalize(normal);
    const Vec3 helper = std::abs(n.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 u = glm::normalize(glm::cross(helper, n));
    const Vec3 v = glm::cross(n, u);
    std::vector<Vec2> q(vertices.size());
    double extent = 0.0;
    for (size_t i = 0; i < vertices.size(); ++i) {
        const Vec3 d = vertices[i] - vertices[0];
        q[i] = {glm::dot(d, u), glm::dot(d, v)};
        extent = std::max({extent, std::abs(q[i].x), std::abs(q[i].y)});
    }
    const double area_eps = kCollinearSine * extent * extent;

    std::vector<int> ring(vertices.size());
    for (size_t i = 0; i < ring.size(); ++i)
        ring[i] = static_cast<int>(i);
    // Drop vertices collinear with both neighbours: they would make zero-area ears.
    // (An erase is O(n), but a pass drops every other vertex of a collinear run, so a
    // few passes do.)
    for (bool changed = true; changed && ring.size() > 3;) {
        changed = false;
        for (size_t k = 0; k < ring.size() && ring.size() > 3; ++k) {
            const size_t m = ring.size();
            const Vec2 &a = q[ring[(k + m - 1) % m]], &b = q[ring[k]],
                       &c = q[ring[(k + 1) % m]];
            const double len = std::hypot(c.x - a.x, c.y - a.y);
            if (std::abs(cross2(a, b, c)) <= kCollinearSine * len * len) {
                ring.erase(ring.begin() + static_cast<long>(k));
                changed = true;
            }
        }
    }

    const int m = static_cast<int>(ring.size());
    std::vector<std::array<int, 3>> triangles;
    triangles.reserve(ring.size() - 2);
    if (m == 3) {
        triangles.push_back({ring[0], ring[1], ring[2]});
        return triangles;
    }

    // The ring as a doubly linked list of positions 0..m−1 (ascending vertex index).
    std::vector<int> prev(m), next(m), stamp(m, 0);
    std::vector<char> alive(m, 1);
    for (int k = 0; k < m; ++k) {
        prev[k] = (k + m - 1) % m;
        next[k] = (k + 1) % m;
    }
    const Grid grid(q, ring);
    std::vector<std::vector<int>> blocked_by(m);  // candidates waiting for a vertex

    struct Candidate {
        double cos;
        int position;
        int stamp;
        bool operator>(const Candidate& o) const {
            return cos != o.cos ? cos > o.cos : position > o.position;
        }
    };
    std::priority_queue<Candidate, std::vector<Candidate>, std::greater<>> queue;
    auto consider = [&](int k) {
        ++stamp[k];
        const Vec2 &a = q[ring[prev[k]]], &b = q[ring[k]], &c = q[ring[next[k]]];
        if (cross2(a, b, c) <= area_eps)
            return;  // reflex or flat: not an ear while its neighbours stay
        queue.push({min_angle_cos(a, b, c), k, stamp[k]});
    };
    // A vertex other than the triangle's inside it (the scan's test), or -1.
    auto blocker = [&](int k) {
        const int ka = prev[k], kc = next[k];
        const Vec2 &a = q[ring[ka]], &b = q[ring[k]], &c = q[ring[kc]];
        const Vec2 p0 = offset_corner(c, a, a, b, area_eps);
        const Vec2 p1 = offset_corner(a, b, b, c, area_eps);
        const Vec2 p2 = offset_corner(b, c, c, a, area_eps);
        // Rounding margin, far above the corners' rounding, far below any cell.
        const double margin = 1e-9 * extent;
        const Vec2 lo{std::min({p0.x, p1.x, p2.x, a.x, b.x, c.x}) - margin,
                      std::min({p0.y, p1.y, p2.y, a.y, b.y, c.y}) - margin};
        const Vec2 hi{std::max({p0.x, p1.x, p2.x, a.x, b.x, c.x}) + margin,
                      std::max({p0.y, p1.y, p2.y, a.y, b.y, c.y}) + margin};
        int found = -1;
        grid.any_in(lo, hi, [&](int l) {
            if (!alive[l] || l == ka || l == k || l == kc)
                return false;
            if (!in_triangle(q[ring[l]], a, b, c, area_eps))
                return false;
            found = l;
            return true;
        });
        return found;
    };

    for (int k = 0; k < m; ++k)
        consider(k);
    for (int left = m; left > 3;) {
        if (queue.empty())
            throw InternalError(
                "triangulate_polygon: no ear found (polygon not simple?)");
        const Candidate top = queue.top();
        queue.pop();
        const int k = top.position;
        if (!alive[k] || top.stamp != stamp[k])
            continue;  // cut off, or evaluated anew since
        if (const int l = blocker(k); l >= 0) {
            blocked_by[l].push_back(k);
            ++stamp[k];  // out of the queue until l is cut off
            continue;
        }
        // Cut off the ear at k.
        const int ka = prev[k], kc = next[k];
        triangles.push_back({ring[ka], ring[k], ring[kc]});
        alive[k] = 0;
        next[ka] = kc;
        prev[kc] = ka;
        --left;
        consider(ka);
        consider(kc);
        for (int w : blocked_by[k])
            if (alive[w] && w != ka && w != kc)
                consider(w);
        blocked_by[k].clear();
        blocked_by[k].shrink_to_fit();
    }
    int first = 0;
    while (!alive[first])
        ++first;
    // The last triangle in the ring's order from its lowest position.
    triangles.push_back({ring[first], ring[next[first]], ring[next[next[first]]]});
    return triangles;
}

}  // namespace femrad
