// Oriented rectangular footprint of a ground robot against obstacle points
// (paper Sec. 2.1, collision cost; issue 3: heading-dependent collision).
//
// The body is a box of length L (body x) x width W (body y), centred on the
// vertex in xy, spanning the vertical band [z_lo, z_hi] above the surface in
// which obstacles touch the body.  Each obstacle point is a sphere of radius
// `margin`.  A footprint collides when a sphere touches the box.
//
// Two implementations of the same geometry:
//  * collides():      FCL (fcl::Box vs fcl::Sphere narrow phase) over the
//                     candidate points of a uniform bucket grid.  Exact; used
//                     on demand (start/goal headings between the 45 deg slots).
//  * collides_fast(): the same box/sphere distance test written out, used to
//                     precompute the 8 heading slots of every vertex during
//                     build_graph().  tests/cpp/test_graph.cpp checks the two
//                     agree on random queries.
// FCL headers stay in cpp/src/footprint.cpp.
//
// Thread safety: immutable after construction; both queries are const and
// may run concurrently.
#pragma once

#include "mmnav/types.hpp"

#include <cstdint>
#include <memory>
#include <vector>

namespace mmnav {

class FootprintChecker {
 public:
  /// `points`: (M,3) [m] obstacle points, world frame.  `length`, `width`
  /// [m] > 0; `margin` [m] >= 0.  `bucket_size` [m] > 0 is the broad-phase
  /// grid cell edge.  Throws std::invalid_argument for bad sizes.
  FootprintChecker(const Points3& points, double length, double width, double margin,
                   double bucket_size);
  ~FootprintChecker();
  FootprintChecker(FootprintChecker&&) noexcept;
  FootprintChecker& operator=(FootprintChecker&&) noexcept;
  FootprintChecker(const FootprintChecker&) = delete;
  FootprintChecker& operator=(const FootprintChecker&) = delete;

  /// FCL check: does the box centred at (x, y) [m], yawed by `heading` [rad],
  /// spanning z in [z_lo, z_hi] [m], touch any obstacle sphere?
  bool collides(double x, double y, double z_lo, double z_hi, double heading) const;
  /// Same answer without FCL (closed-form box/sphere distance).
  bool collides_fast(double x, double y, double z_lo, double z_hi, double heading) const;

  /// Does the box touch an obstacle anywhere while it rotates in place about
  /// (x, y) from heading `from` through the signed angle `delta` [rad]
  /// (|delta| <= pi), ends included?  Exact for margin 0 (closed form: the
  /// headings at which each point lies in the box form intervals); with a
  /// margin the box is grown by it along both axes, which contains every
  /// sphere contact, so the answer errs only towards "collides".
  bool sweep_collides(double x, double y, double z_lo, double z_hi, double from, double delta) const;

  /// collides_fast() at each of `n` (<= 32) headings [rad] in one pass over
  /// the points: bit i of the result is set <=> the box at headings[i]
  /// collides.  Answers exactly as n separate calls.
  std::uint32_t colliding_headings(double x, double y, double z_lo, double z_hi, const double* headings,
                                   int n) const;
  /// sweep_collides() of `n` (<= 32) rotations, from[i] through the same
  /// signed `delta` [rad], in one pass over the points: bit i of the result
  /// is set <=> rotation i collides.  Answers exactly as n separate calls.
  std::uint32_t colliding_sweeps(double x, double y, double z_lo, double z_hi, const double* from, int n,
                                 double delta) const;

  /// Does the box collide anywhere while it translates along its own axis:
  /// for each i < n (<= 32), the box yawed by headings[i] [rad] moves from
  /// (x, y) by lengths[i] [m] (> 0) along that heading while its vertical band
  /// [z_lo, z_hi] [m] shifts linearly by rises[i] [m], ends included?  Bit i
  /// of the result is set <=> motion i collides.  Closed form: a point's
  /// body-frame offset gives the interval of motion parameters at which it
  /// lies in the (margin-rounded) box in xy; over that interval the band
  /// sweeps one z interval.  Exact for margin 0; with a margin the z test
  /// grows the band by the margin separately from xy, which contains every
  /// sphere contact, so the answer errs only towards "collides".
  std::uint32_t colliding_translations(double x, double y, double z_lo, double z_hi, const double* headings,
                                       const double* lengths, const double* rises, int n) const;

  /// Smallest xy distance [m] from (x, y) to an obstacle point whose z lies
  /// in [z_lo - margin, z_hi + margin], searching up to `radius` [m]; +inf if
  /// none is that close.
  double nearest_xy(double x, double y, double z_lo, double z_hi, double radius) const;

  double length() const;
  double width() const;
  double margin() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mmnav
