// Native OMPL planner on manip's exact arm model (C++17, OMPL 1.5).
//
//   plan SCENE --planner NAME [--seed S] [--time T] [--pool N] [--cell C] [--no-self]
//   plan SCENE --check STATES [--skin S] [--no-self]
//
// SCENE is the text file tools/ompl_native/compare.py writes (`scene_text`): one keyword a
// line (envelope, base, links, start, goal, ellipse, wall, spacing, goal_state).
//
// The model is manip/scene/geometry.py's, in the same floating-point operations:
// - state: absolute link angles, a compound of SO2 spaces (weight 1 each);
// - joints from the base by a running sum of l_k (cos, sin) theta_k, the base added last
//   (manip.scene.geometry.chain_joints);
// - every joint strictly inside [s, W - s] x [s, H - s];
// - every link (segment) strictly outside every ellipse scaled about its centre by
//   k = 1 + s / (its smallest semi-axis), the exact segment-against-unit-disk test in the
//   ellipse's frame (manip.scene.geometry.segment_hits_ellipse);
// - every link farther than s from every wall segment, touching by orientation tests
//   (manip.scene.geometry.segment_hits_segment, point_segment_distance);
// - self-contact (on unless --no-self): two links i, j >= i + 2 touch where their exact
//   segment distance is <= max(1e-9 (l_i + l_j), s); neighbours touch where their turn comes
//   within 1e-9 rad of an odd multiple of pi (manip.scene.geometry.self_contact_pairs, turn_folds).
// s is the skin: 0 gives manip's exact contact rules; the planner uses s = spacing / 2.
//
// Motion resolution, proven. Along a motion (each angle straight by its SO2 shortest
// difference D_k), a point of the arm moves at most sum_k l_k |D_k| = L (a point of link j
// moves along a curve no longer than sum_{k<=j} l_k |D_k|), and so does the difference of
// any two points (y - x is a sum of the same link vectors). The motion is checked at m =
// ceil(L / d) equal steps, d = 2 s, so between two checked states a point is within d / 2 = s
// of where it was at one of them. A state that passes the checks above keeps every point
// farther than s from the envelope's edge and from every wall, out of the ellipse grown by s
// (k E contains E + disk(s): E contains the disk of its smallest semi-axis b at its centre,
// so k E = E + (s / b) E), and non-neighbours farther than s apart: nothing touches between
// checked states either. Neighbours' folding is tested exactly over the whole motion (their
// turn moves linearly, `turn_folds` of its two ends).
//
// Output (plan mode): one JSON object on stdout: solved (an exact solution), planner, seed,
// cpu_s (process CPU time: the goal-state pool and the solve), pool_s, wall_s, goal_states,
// skin, spacing, checks (states checked), tip_error, path (absolute angles, unwrapped from the
// start: each step by its SO2 shortest difference). Check mode: one line a state, the bits of
// what it touches: 1 envelope, 2 ellipse, 4 wall, 8 non-neighbour links, 16 folded neighbours.

#include <ompl/base/MotionValidator.h>
#include <ompl/base/ProjectionEvaluator.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateSpace.h>
#include <ompl/base/goals/GoalSampleableRegion.h>
#include <ompl/base/spaces/SO2StateSpace.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/kpiece/BKPIECE1.h>
#include <ompl/geometric/planners/kpiece/KPIECE1.h>
#include <ompl/geometric/planners/kpiece/LBKPIECE1.h>
#include <ompl/geometric/planners/pdst/PDST.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/stride/STRIDE.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;

static const double PI = M_PI;
static const double TWO_PI = 2.0 * M_PI;
static const double SELF_TOL = 1e-9;  // manip.scene.geometry.SELF_CONTACT_TOL

static double cpu_s()
{
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static double wall_s()
{
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Ellipse
{
    double cx, cy, rx, ry, angle;
};
struct Wall
{
    double ax, ay, bx, by;
};

struct Scene
{
    std::string name = "scene";
    double W = 0, H = 0, bx = 0, by = 0;
    std::vector<double> len, start;
    double gx = 0, gy = 0, tol = 0;
    std::vector<Ellipse> ell;
    std::vector<Wall> walls;
    double spacing = 0;  // d: the check spacing of point displacement; skin d / 2
    std::vector<std::vector<double>> goal_states;
};

static std::vector<double> read_doubles(std::istringstream &in)
{
    std::vector<double> v;
    double x;
    while (in >> x)
        v.push_back(x);
    return v;
}

static Scene load_scene(const std::string &path)
{
    std::ifstream f(path);
    if (!f)
        throw std::runtime_error("cannot read " + path);
    Scene s;
    std::string line;
    while (std::getline(f, line))
    {
        std::istringstream in(line);
        std::string key;
        if (!(in >> key) || key[0] == '#')
            continue;
        if (key == "name")
        {
            in >> s.name;
            continue;
        }
        std::vector<double> v = read_doubles(in);
        auto need = [&](size_t k) {
            if (v.size() != k)
                throw std::runtime_error(path + ": " + key + " takes " + std::to_string(k) + " numbers");
        };
        if (key == "envelope")
            need(2), s.W = v[0], s.H = v[1];
        else if (key == "base")
            need(2), s.bx = v[0], s.by = v[1];
        else if (key == "links")
            s.len = v;
        else if (key == "start")
            s.start = v;
        else if (key == "goal")
            need(3), s.gx = v[0], s.gy = v[1], s.tol = v[2];
        else if (key == "ellipse")
            need(5), s.ell.push_back({v[0], v[1], v[2], v[3], v[4]});
        else if (key == "wall")
            need(4), s.walls.push_back({v[0], v[1], v[2], v[3]});
        else if (key == "spacing")
            need(1), s.spacing = v[0];
        else if (key == "goal_state")
            s.goal_states.push_back(v);
        else
            throw std::runtime_error(path + ": unknown key " + key);
    }
    if (s.len.empty() || s.start.size() != s.len.size())
        throw std::runtime_error(path + ": links and start must have the same count, at least one");
    for (auto &g : s.goal_states)
        if (g.size() != s.len.size())
            throw std::runtime_error(path + ": goal_state needs one angle a link");
    return s;
}

// ---- exact geometry (manip/scene/geometry.py, operation for operation) ----

static inline double orient(double ax, double ay, double bx, double by, double cx, double cy)
{
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
}

static inline bool on_segment(double ax, double ay, double bx, double by, double cx, double cy)
{
    return std::min(ax, bx) <= cx && cx <= std::max(ax, bx) && std::min(ay, by) <= cy && cy <= std::max(ay, by);
}

static bool segment_hits_segment(double px, double py, double qx, double qy, double ax, double ay, double bx,
                                 double by)
{
    double d1 = orient(ax, ay, bx, by, px, py), d2 = orient(ax, ay, bx, by, qx, qy);
    double d3 = orient(px, py, qx, qy, ax, ay), d4 = orient(px, py, qx, qy, bx, by);
    bool proper = ((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0));
    bool touch = (d1 == 0 && on_segment(ax, ay, bx, by, px, py)) || (d2 == 0 && on_segment(ax, ay, bx, by, qx, qy)) ||
                 (d3 == 0 && on_segment(px, py, qx, qy, ax, ay)) || (d4 == 0 && on_segment(px, py, qx, qy, bx, by));
    return proper || touch;
}

static inline double point_segment_distance(double cx, double cy, double ax, double ay, double bx, double by)
{
    double dx = bx - ax, dy = by - ay;
    double dd = dx * dx + dy * dy;
    double t = 0.0;
    if (dd > 0.0)
        t = std::min(std::max(((cx - ax) * dx + (cy - ay) * dy) / dd, 0.0), 1.0);
    double ex = cx - (ax + t * dx), ey = cy - (ay + t * dy);
    return std::sqrt(ex * ex + ey * ey);
}

static double segment_distance(double px, double py, double qx, double qy, double ax, double ay, double bx, double by)
{
    if (segment_hits_segment(px, py, qx, qy, ax, ay, bx, by))
        return 0.0;
    return std::min(std::min(point_segment_distance(px, py, ax, ay, bx, by), point_segment_distance(qx, qy, ax, ay, bx, by)),
                    std::min(point_segment_distance(ax, ay, px, py, qx, qy), point_segment_distance(bx, by, px, py, qx, qy)));
}

// the ends' four point-segment distances (manip.scene.geometry.chains_clear's `near`)
static double ends_distance(double px, double py, double qx, double qy, double ax, double ay, double bx, double by)
{
    return std::min(std::min(point_segment_distance(px, py, ax, ay, bx, by), point_segment_distance(qx, qy, ax, ay, bx, by)),
                    std::min(point_segment_distance(ax, ay, px, py, qx, qy), point_segment_distance(bx, by, px, py, qx, qy)));
}

static bool turn_folds(double from, double to)
{
    double lo = std::min(from, to) - SELF_TOL;
    double hi = std::max(from, to) + SELF_TOL;
    double fold = PI + TWO_PI * std::ceil((lo - PI) / TWO_PI);
    return fold <= hi;
}

// SO2StateSpace::interpolate's way from a to b
static inline double so2_diff(double a, double b)
{
    double d = b - a;
    if (std::fabs(d) <= PI)
        return d;
    return d > 0.0 ? d - TWO_PI : d + TWO_PI;
}

enum : unsigned
{
    ENVELOPE = 1,
    ELLIPSE = 2,
    WALL = 4,
    SELF = 8,
    FOLD = 16
};

class Checker
{
public:
    Checker(const Scene &sc, double skin, bool self) : sc_(sc), n_(sc.len.size()), jx_(n_ + 1), jy_(n_ + 1)
    {
        set_skin(skin);
        self_ = self;
    }

    void set_skin(double skin)
    {
        skin_ = skin;
        frames_.clear();
        for (const auto &e : sc_.ell)
        {
            double k = 1.0 + skin / std::min(e.rx, e.ry);
            frames_.push_back({std::cos(e.angle), std::sin(e.angle), e.rx * k, e.ry * k});
        }
    }
    double skin() const { return skin_; }
    bool self() const { return self_; }

    void joints(const double *a) const
    {
        double x = 0.0, y = 0.0;
        jx_[0] = sc_.bx;
        jy_[0] = sc_.by;
        for (size_t k = 0; k < n_; ++k)
        {
            x += std::cos(a[k]) * sc_.len[k];
            y += std::sin(a[k]) * sc_.len[k];
            jx_[k + 1] = x + sc_.bx;
            jy_[k + 1] = y + sc_.by;
        }
    }

    // bits of what the state touches; all: every test (else the first that fails)
    unsigned flags(const double *a, bool all) const
    {
        ++checks;
        joints(a);
        unsigned out = 0;
        const double s = skin_, W = sc_.W - s, H = sc_.H - s;
        for (size_t k = 0; k <= n_; ++k)
            if (!(jx_[k] > s && jx_[k] < W && jy_[k] > s && jy_[k] < H))
            {
                out |= ENVELOPE;
                break;
            }
        if (out && !all)
            return out;
        for (size_t o = 0; o < sc_.ell.size() && !(out & ELLIPSE); ++o)
        {
            const Ellipse &e = sc_.ell[o];
            const Frame &f = frames_[o];
            for (size_t k = 0; k < n_; ++k)
            {
                double dx = jx_[k] - e.cx, dy = jy_[k] - e.cy;
                double ax = (f.c * dx + f.s * dy) / f.rx, ay = (-f.s * dx + f.c * dy) / f.ry;
                dx = jx_[k + 1] - e.cx, dy = jy_[k + 1] - e.cy;
                double bx = (f.c * dx + f.s * dy) / f.rx, by = (-f.s * dx + f.c * dy) / f.ry;
                double ux = bx - ax, uy = by - ay;
                double dd = ux * ux + uy * uy;
                double t = dd > 0.0 ? -(ax * ux + ay * uy) / dd : 0.0;
                t = std::min(std::max(t, 0.0), 1.0);
                double cx = ax + t * ux, cy = ay + t * uy;
                if (cx * cx + cy * cy <= 1.0)
                {
                    out |= ELLIPSE;
                    break;
                }
            }
        }
        if (out && !all)
            return out;
        for (size_t w = 0; w < sc_.walls.size() && !(out & WALL); ++w)
        {
            const Wall &g = sc_.walls[w];
            for (size_t k = 0; k < n_; ++k)
            {
                double px = jx_[k], py = jy_[k], qx = jx_[k + 1], qy = jy_[k + 1];
                if (s > 0.0 && (std::min(px, qx) > std::max(g.ax, g.bx) + s || std::max(px, qx) < std::min(g.ax, g.bx) - s ||
                                std::min(py, qy) > std::max(g.ay, g.by) + s || std::max(py, qy) < std::min(g.ay, g.by) - s))
                    continue;  // boxes more than s apart
                if (segment_hits_segment(px, py, qx, qy, g.ax, g.ay, g.bx, g.by) ||
                    (s > 0.0 && !(ends_distance(px, py, qx, qy, g.ax, g.ay, g.bx, g.by) > s)))
                {
                    out |= WALL;
                    break;
                }
            }
        }
        if (out && !all)
            return out;
        if (!self_)
            return out;
        for (size_t k = 0; k + 1 < n_; ++k)
            if (turn_folds(a[k + 1] - a[k], a[k + 1] - a[k]))
            {
                out |= FOLD;
                break;
            }
        if (out && !all)
            return out;
        for (size_t i = 0; i + 2 < n_ && !(out & SELF); ++i)
        {
            double px = jx_[i], py = jy_[i], qx = jx_[i + 1], qy = jy_[i + 1];
            double lox = std::min(px, qx), hix = std::max(px, qx), loy = std::min(py, qy), hiy = std::max(py, qy);
            for (size_t j = i + 2; j < n_; ++j)
            {
                double e = std::max(SELF_TOL * (sc_.len[i] + sc_.len[j]), s);
                double ax = jx_[j], ay = jy_[j], bx = jx_[j + 1], by = jy_[j + 1];
                if (std::min(ax, bx) > hix + e || std::max(ax, bx) < lox - e || std::min(ay, by) > hiy + e ||
                    std::max(ay, by) < loy - e)
                    continue;  // boxes more than e apart
                if (segment_distance(px, py, qx, qy, ax, ay, bx, by) <= e)
                {
                    out |= SELF;
                    break;
                }
            }
        }
        return out;
    }

    bool valid(const double *a) const { return flags(a, false) == 0; }

    // neighbours folding anywhere along the straight motion from a by the differences d
    bool folds_along(const double *a, const double *d) const
    {
        if (!self_)
            return false;
        for (size_t k = 0; k + 1 < n_; ++k)
        {
            double from = a[k + 1] - a[k];
            if (turn_folds(from, from + (d[k + 1] - d[k])))
                return true;
        }
        return false;
    }

    double tip_error(const double *a) const
    {
        joints(a);
        double ex = jx_[n_] - sc_.gx, ey = jy_[n_] - sc_.gy;
        return std::sqrt(ex * ex + ey * ey);
    }
    double tip_x() const { return jx_[n_]; }
    double tip_y() const { return jy_[n_]; }

    mutable long checks = 0;

private:
    struct Frame
    {
        double c, s, rx, ry;
    };
    const Scene &sc_;
    size_t n_;
    double skin_ = 0.0;
    bool self_ = true;
    std::vector<Frame> frames_;
    mutable std::vector<double> jx_, jy_;
};

// ---- OMPL glue ----

static void to_angles(const ob::State *s, size_t n, double *a)
{
    const auto *c = s->as<ob::CompoundState>();
    for (size_t k = 0; k < n; ++k)
        a[k] = c->as<ob::SO2StateSpace::StateType>(k)->value;
}

static void from_angles(ob::State *s, size_t n, const double *a)
{
    auto *c = s->as<ob::CompoundState>();
    for (size_t k = 0; k < n; ++k)
        c->as<ob::SO2StateSpace::StateType>(k)->value = std::remainder(a[k], TWO_PI);
}

class ArmValidity : public ob::StateValidityChecker
{
public:
    ArmValidity(const ob::SpaceInformationPtr &si, const Checker &chk, size_t n)
      : ob::StateValidityChecker(si), chk_(chk), n_(n), a_(n)
    {
    }
    bool isValid(const ob::State *s) const override
    {
        to_angles(s, n_, a_.data());
        return chk_.valid(a_.data());
    }

private:
    const Checker &chk_;
    size_t n_;
    mutable std::vector<double> a_;
};

// Checks a motion at m = ceil(L / d) equal steps (L = sum l_k |D_k|), the end state first, then
// the steps in bisection order; folded neighbours exactly over the whole motion.
class ArmMotion : public ob::MotionValidator
{
public:
    ArmMotion(const ob::SpaceInformationPtr &si, const Checker &chk, const Scene &sc, double d)
      : ob::MotionValidator(si), chk_(chk), sc_(sc), n_(sc.len.size()), d_(d), a_(n_), b_(n_), diff_(n_), x_(n_)
    {
    }

    bool checkMotion(const ob::State *s1, const ob::State *s2) const override
    {
        int m = prepare(s1, s2);
        if (chk_.folds_along(a_.data(), diff_.data()) || !si_->isValid(s2))
        {
            invalid_++;
            return false;
        }
        // bisection order over the interior steps 1 .. m - 1
        std::vector<std::pair<int, int>> queue{{1, m - 1}};
        size_t head = 0;
        while (head < queue.size())
        {
            auto [lo, hi] = queue[head++];
            if (lo > hi)
                continue;
            int mid = (lo + hi) / 2;
            if (!state_ok(mid, m))
            {
                invalid_++;
                return false;
            }
            queue.push_back({lo, mid - 1});
            queue.push_back({mid + 1, hi});
        }
        valid_++;
        return true;
    }

    bool checkMotion(const ob::State *s1, const ob::State *s2, std::pair<ob::State *, double> &lastValid) const override
    {
        int m = prepare(s1, s2);
        // the first fold along the motion ends it as an invalid step: find the step it is in
        int bad = m + 1;
        if (chk_.folds_along(a_.data(), diff_.data()))
        {
            for (int k = 1; k <= m; ++k)
            {
                std::vector<double> dk(n_);
                for (size_t i = 0; i < n_; ++i)
                    dk[i] = diff_[i] * double(k) / m;
                if (chk_.folds_along(a_.data(), dk.data()))
                {
                    bad = k;
                    break;
                }
            }
        }
        for (int k = 1; k <= m; ++k)
        {
            if (k >= bad || !state_ok(k, m))
            {
                if (lastValid.first != nullptr)
                    si_->getStateSpace()->interpolate(s1, s2, double(k - 1) / m, lastValid.first);
                lastValid.second = double(k - 1) / m;
                invalid_++;
                return false;
            }
        }
        valid_++;
        return true;
    }

private:
    int prepare(const ob::State *s1, const ob::State *s2) const
    {
        to_angles(s1, n_, a_.data());
        to_angles(s2, n_, b_.data());
        double L = 0.0;
        for (size_t k = 0; k < n_; ++k)
        {
            diff_[k] = so2_diff(a_[k], b_[k]);
            L += sc_.len[k] * std::fabs(diff_[k]);
        }
        return std::max(1, int(std::ceil(L / d_)));
    }

    bool state_ok(int k, int m) const
    {
        double f = double(k) / m;
        for (size_t i = 0; i < n_; ++i)
            x_[i] = a_[i] + diff_[i] * f;
        return chk_.valid(x_.data());
    }

    const Checker &chk_;
    const Scene &sc_;
    size_t n_;
    double d_;
    mutable std::vector<double> a_, b_, diff_, x_;
};

class TipProjection : public ob::ProjectionEvaluator
{
public:
    TipProjection(const ob::StateSpace *space, const Scene &sc, double cell)
      : ob::ProjectionEvaluator(space), sc_(sc), cell_(cell), a_(sc.len.size())
    {
    }
    unsigned int getDimension() const override { return 2; }
    void defaultCellSizes() override { cellSizes_ = {cell_, cell_}; }
    void project(const ob::State *state, Eigen::Ref<Eigen::VectorXd> out) const override
    {
        to_angles(state, a_.size(), a_.data());
        double x = 0.0, y = 0.0;
        for (size_t k = 0; k < a_.size(); ++k)
        {
            x += std::cos(a_[k]) * sc_.len[k];
            y += std::sin(a_[k]) * sc_.len[k];
        }
        out[0] = x + sc_.bx;
        out[1] = y + sc_.by;
    }

private:
    const Scene &sc_;
    double cell_;
    mutable std::vector<double> a_;
};

class TipGoal : public ob::GoalSampleableRegion
{
public:
    TipGoal(const ob::SpaceInformationPtr &si, const Checker &chk, const std::vector<std::vector<double>> &pool,
            double tol)
      : ob::GoalSampleableRegion(si), chk_(chk), pool_(pool), a_(si->getStateDimension())
    {
        setThreshold(tol);
    }
    double distanceGoal(const ob::State *s) const override
    {
        to_angles(s, a_.size(), a_.data());
        return chk_.tip_error(a_.data());
    }
    void sampleGoal(ob::State *s) const override
    {
        from_angles(s, a_.size(), pool_[k_++ % pool_.size()].data());
    }
    unsigned int maxSampleCount() const override { return pool_.size(); }

private:
    const Checker &chk_;
    const std::vector<std::vector<double>> &pool_;
    mutable std::vector<double> a_;
    mutable size_t k_ = 0;
};

// ---- goal states: random smooth arms, the last two links solved analytically, or damped least
// squares on the tip from a random smooth arm ----

static void random_arm(const Scene &sc, ompl::RNG &rng, std::vector<double> &a)
{
    static const double spreads[] = {PI, 1.0, 0.5, 0.25, 0.1};
    double spread = spreads[rng.uniformInt(0, 4)];
    a[0] = rng.uniformReal(-PI, PI);
    for (size_t k = 1; k < a.size(); ++k)
        a[k] = a[k - 1] + rng.uniformReal(-spread, spread);
}

// the last two links' angles that put the tip on the goal, from joint n - 2; false if out of reach
static bool two_link(const Scene &sc, std::vector<double> &a, bool elbow)
{
    size_t n = a.size();
    double x = sc.bx, y = sc.by;
    for (size_t k = 0; k + 2 < n; ++k)
        x += std::cos(a[k]) * sc.len[k], y += std::sin(a[k]) * sc.len[k];
    double l1 = n >= 2 ? sc.len[n - 2] : 0.0, l2 = sc.len[n - 1];
    double dx = sc.gx - x, dy = sc.gy - y, r = std::sqrt(dx * dx + dy * dy);
    if (n < 2)
    {
        a[0] = std::atan2(dy, dx);
        return true;
    }
    if (r > l1 + l2 || r < std::fabs(l1 - l2) || r == 0.0)
        return false;
    double c = (r * r + l1 * l1 - l2 * l2) / (2.0 * r * l1);
    double phi = std::atan2(dy, dx), alpha = std::acos(std::max(-1.0, std::min(1.0, c)));
    a[n - 2] = elbow ? phi + alpha : phi - alpha;
    double ex = sc.gx - (x + std::cos(a[n - 2]) * l1), ey = sc.gy - (y + std::sin(a[n - 2]) * l1);
    a[n - 1] = std::atan2(ey, ex);
    return true;
}

static bool dls(const Scene &sc, const Checker &chk, std::vector<double> &a)
{
    size_t n = a.size();
    double lam2 = 0.01 * sc.tol * sc.tol + 1e-12;
    for (int it = 0; it < 300; ++it)
    {
        double x = sc.bx, y = sc.by;
        for (size_t k = 0; k < n; ++k)
            x += std::cos(a[k]) * sc.len[k], y += std::sin(a[k]) * sc.len[k];
        double ex = sc.gx - x, ey = sc.gy - y;
        if (std::sqrt(ex * ex + ey * ey) <= 0.5 * sc.tol)
            return chk.tip_error(a.data()) <= sc.tol;
        // J (2 x n): d tip / d a_k = l_k (-sin a_k, cos a_k); step J^T (J J^T + lam2 I)^-1 e
        double m00 = lam2, m01 = 0.0, m11 = lam2;
        for (size_t k = 0; k < n; ++k)
        {
            double jx = -std::sin(a[k]) * sc.len[k], jy = std::cos(a[k]) * sc.len[k];
            m00 += jx * jx, m01 += jx * jy, m11 += jy * jy;
        }
        double det = m00 * m11 - m01 * m01;
        double ux = (m11 * ex - m01 * ey) / det, uy = (-m01 * ex + m00 * ey) / det;
        double big = 0.0;
        std::vector<double> step(n);
        for (size_t k = 0; k < n; ++k)
        {
            step[k] = -std::sin(a[k]) * sc.len[k] * ux + std::cos(a[k]) * sc.len[k] * uy;
            big = std::max(big, std::fabs(step[k]));
        }
        double scale = big > 0.2 ? 0.2 / big : 1.0;
        for (size_t k = 0; k < n; ++k)
            a[k] += scale * step[k];
    }
    return false;
}

static std::vector<std::vector<double>> goal_pool(const Scene &sc, const Checker &chk, ompl::RNG &rng, size_t want,
                                                  double budget_s)
{
    std::vector<std::vector<double>> pool;
    for (const auto &g : sc.goal_states)
        if (chk.valid(g.data()) && chk.tip_error(g.data()) <= sc.tol)
            pool.push_back(g);
    double t0 = cpu_s();
    std::vector<double> a(sc.len.size());
    long tries = 0;
    while (pool.size() < want && cpu_s() - t0 < budget_s)
    {
        random_arm(sc, rng, a);
        if (tries++ % 2 == 0)
        {
            for (bool elbow : {true, false})
                if (two_link(sc, a, elbow) && chk.tip_error(a.data()) <= sc.tol && chk.valid(a.data()))
                    pool.push_back(a);
        }
        else if (dls(sc, chk, a) && chk.valid(a.data()))
            pool.push_back(a);
    }
    return pool;
}

static ob::PlannerPtr make_planner(const std::string &name, const ob::SpaceInformationPtr &si)
{
    if (name == "RRTConnect")
        return std::make_shared<og::RRTConnect>(si);
    if (name == "RRT")
        return std::make_shared<og::RRT>(si);
    if (name == "KPIECE1")
        return std::make_shared<og::KPIECE1>(si);
    if (name == "BKPIECE1")
        return std::make_shared<og::BKPIECE1>(si);
    if (name == "LBKPIECE1")
        return std::make_shared<og::LBKPIECE1>(si);
    if (name == "STRIDE")
        return std::make_shared<og::STRIDE>(si);
    if (name == "PDST")
        return std::make_shared<og::PDST>(si);
    throw std::runtime_error("unknown planner " + name);
}

static void print_path(std::ostream &out, const std::vector<std::vector<double>> &path)
{
    char buf[32];
    out << "[";
    for (size_t i = 0; i < path.size(); ++i)
    {
        out << (i ? ",[" : "[");
        for (size_t k = 0; k < path[i].size(); ++k)
        {
            std::snprintf(buf, sizeof buf, "%.17g", path[i][k]);
            out << (k ? "," : "") << buf;
        }
        out << "]";
    }
    out << "]";
}

static int check_mode(const Scene &sc, const std::string &states, double skin, bool self)
{
    Checker chk(sc, skin, self);
    std::ifstream f(states);
    if (!f)
        throw std::runtime_error("cannot read " + states);
    size_t count;
    f >> count;
    std::vector<double> a(sc.len.size());
    for (size_t i = 0; i < count; ++i)
    {
        for (auto &x : a)
            f >> x;
        if (!f)
            throw std::runtime_error(states + ": short");
        std::cout << chk.flags(a.data(), true) << "\n";
    }
    return 0;
}

static int plan_mode(const Scene &sc, const std::string &planner, int seed, double time_s, size_t want,
                     double cell, bool self)
{
    double c0 = cpu_s(), w0 = wall_s();
    ompl::RNG::setSeed(seed + 1);
    ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
    size_t n = sc.len.size();
    double spacing = sc.spacing;
    Checker chk(sc, 0.0, self);
    bool start_ok = chk.valid(sc.start.data());  // the exact rules: a start that touches is no start
    chk.set_skin(0.5 * spacing);
    // the skin may not exceed the start's clearance: halve it (and the spacing) until the start passes
    for (int k = 0; start_ok && k < 60 && !chk.valid(sc.start.data()); ++k)
    {
        spacing *= 0.5;
        chk.set_skin(0.5 * spacing);
    }
    start_ok = start_ok && chk.valid(sc.start.data());
    ompl::RNG rng;
    std::vector<std::vector<double>> pool;
    if (start_ok)
        pool = goal_pool(sc, chk, rng, want, 0.3 * time_s);
    double pool_s = cpu_s() - c0;

    auto space = std::make_shared<ob::CompoundStateSpace>();
    for (size_t k = 0; k < n; ++k)
        space->addSubspace(std::make_shared<ob::SO2StateSpace>(), 1.0);
    if (cell <= 0.0)
        cell = std::max(sc.W, sc.H) / 32.0;
    space->registerDefaultProjection(std::make_shared<TipProjection>(space.get(), sc, cell));
    og::SimpleSetup ss(space);
    auto si = ss.getSpaceInformation();
    ss.setStateValidityChecker(std::make_shared<ArmValidity>(si, chk, n));
    si->setMotionValidator(std::make_shared<ArmMotion>(si, chk, sc, spacing));
    ob::ScopedState<> start(space);
    from_angles(start.get(), n, sc.start.data());
    ss.setStartState(start);
    ss.setGoal(std::make_shared<TipGoal>(si, chk, pool, sc.tol));
    ss.setPlanner(make_planner(planner, si));

    bool solved = false;
    std::string status = start_ok ? "" : "start invalid";
    std::vector<std::vector<double>> path;
    double tip_error = -1.0;
    bool bidirectional = planner == "RRTConnect" || planner == "BKPIECE1" || planner == "LBKPIECE1";
    if (start_ok && pool.empty() && bidirectional)
        status = "no goal state sampled";
    else if (start_ok)
    {
        ss.setup();
        double limit = time_s;
        ob::PlannerTerminationCondition ptc([&] { return cpu_s() - c0 >= limit; });
        ob::PlannerStatus st = ss.solve(ptc);
        status = st.asString();
        solved = st == ob::PlannerStatus::EXACT_SOLUTION;
        if (solved)
        {
            const auto &p = ss.getSolutionPath();
            std::vector<double> cur = sc.start, a(n), b(n);
            to_angles(p.getState(0), n, a.data());
            for (size_t k = 0; k < n; ++k)  // the start as given, unwrapped
                cur[k] = sc.start[k] + so2_diff(std::remainder(sc.start[k], TWO_PI), a[k]);
            path.push_back(cur);
            for (size_t i = 1; i < p.getStateCount(); ++i)
            {
                to_angles(p.getState(i), n, b.data());
                for (size_t k = 0; k < n; ++k)
                    cur[k] += so2_diff(a[k], b[k]);
                path.push_back(cur);
                a = b;
            }
            tip_error = chk.tip_error(path.back().data());
        }
    }
    double cpu = cpu_s() - c0, wall = wall_s() - w0;
    std::cout.precision(17);
    std::cout << "{\"scene\":\"" << sc.name << "\",\"planner\":\"" << planner << "\",\"seed\":" << seed
              << ",\"solved\":" << (solved ? "true" : "false") << ",\"status\":\"" << status << "\",\"cpu_s\":" << cpu
              << ",\"pool_s\":" << pool_s << ",\"wall_s\":" << wall << ",\"goal_states\":" << pool.size()
              << ",\"self\":" << (self ? "true" : "false") << ",\"skin\":" << chk.skin() << ",\"spacing\":" << spacing
              << ",\"cell\":" << cell << ",\"checks\":" << chk.checks << ",\"tip_error\":" << tip_error << ",\"path\":";
    print_path(std::cout, path);
    std::cout << "}" << std::endl;
    return 0;
}

int main(int argc, char **argv)
{
    try
    {
        if (argc < 2)
            throw std::runtime_error("usage: plan SCENE --planner NAME [--seed S] [--time T] [--pool N] [--cell C] "
                                     "[--no-self] | plan SCENE --check STATES [--skin S] [--no-self]");
        Scene sc = load_scene(argv[1]);
        std::string planner, check;
        int seed = 0;
        double time_s = 5.0, cell = 0.0, skin = 0.0;
        size_t want = 50;
        bool self = true;
        for (int i = 2; i < argc; ++i)
        {
            std::string arg = argv[i];
            auto value = [&]() -> std::string {
                if (i + 1 >= argc)
                    throw std::runtime_error(arg + " needs a value");
                return argv[++i];
            };
            if (arg == "--planner")
                planner = value();
            else if (arg == "--seed")
                seed = std::stoi(value());
            else if (arg == "--time")
                time_s = std::stod(value());
            else if (arg == "--pool")
                want = std::stoul(value());
            else if (arg == "--cell")
                cell = std::stod(value());
            else if (arg == "--skin")
                skin = std::stod(value());
            else if (arg == "--check")
                check = value();
            else if (arg == "--no-self")
                self = false;
            else
                throw std::runtime_error("unknown argument " + arg);
        }
        if (!check.empty())
            return check_mode(sc, check, skin, self);
        if (planner.empty())
            throw std::runtime_error("--planner or --check is needed");
        if (sc.spacing <= 0.0)
            throw std::runtime_error("the scene needs a positive spacing");
        return plan_mode(sc, planner, seed, time_s, want, cell, self);
    }
    catch (const std::exception &e)
    {
        std::cerr << "plan: " << e.what() << std::endl;
        return 2;
    }
}
