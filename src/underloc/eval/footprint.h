#pragma once
// Footprint-overlap ground truth (Larsen & Pizarro 2026): two images show the same place when the
// seafloor patches they see overlap, not when their camera positions are close.
//
// CONVENTION (written once, here): world x east, y north, z up, metres; the seafloor is the plane
// `altitude_m` below the camera centre (flat, at the image's depth). Camera frame as OpenCV: x
// right in the image, y down, z along the optical axis. `R_world_camera` (row-major 3×3) rotates
// camera vectors into the world. A navigation attitude (heading clockwise from north, pitch, roll,
// radians) maps to the nadir camera whose image "up" points along the heading, then pitched about
// the camera x axis and rolled about its y axis (NadirCameraRotation; the simulator's
// CameraRotation). The footprint is the image rectangle's corners (pixel edges, −0.5 … w − 0.5 with
// pixel centres at integers) cast onto that plane: a convex quadrilateral whenever every corner ray
// hits it.
//
// overlap(a, b) = area(A ∩ B) / min(area A, area B) (intersection over the smaller footprint);
// IoU = area(A ∩ B) / area(A ∪ B) is reported too. Intersections are exact (convex polygon
// clipping); a uniform grid over the database footprints' bounding boxes keeps |Q| × |D| fast.
#include <array>
#include <cstddef>
#include <optional>
#include <vector>

#include "underloc/eval/ground_truth.h"

namespace underloc::eval {

using Polygon = std::vector<Point2>;  // vertices in order (either orientation)

struct PinholeIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pixels
  int width = 0, height = 0;              // pixels
};

struct FootprintPose {
  double x_m = 0, y_m = 0;  // camera centre, east / north
  double altitude_m = 0;    // above the seafloor (> 0)
  std::array<double, 9> R_world_camera = {1, 0, 0, 0, -1, 0, 0, 0, -1};  // row-major
};

// Rotation of a nadir camera from a navigation attitude (see the convention above).
std::array<double, 9> NadirCameraRotation(double heading_rad, double pitch_rad, double roll_rad);

// The image's footprint on the seafloor; nullopt when the altitude is not > 0 or a corner ray does
// not reach the plane in front of the camera.
std::optional<Polygon> GroundFootprint(const FootprintPose& pose, const PinholeIntrinsics& camera);

double PolygonArea(const Polygon& p);  // absolute area
// Intersection of two convex polygons (Sutherland–Hodgman); empty when they do not overlap.
Polygon ConvexIntersection(const Polygon& a, const Polygon& b);

struct FootprintOverlap {
  double overlap = 0;  // intersection / smaller area
  double iou = 0;      // intersection / union
};
FootprintOverlap Overlap(const Polygon& a, const Polygon& b);

struct FootprintPair {
  int db = -1;
  std::size_t query = 0;
  FootprintOverlap overlap;
};

struct FootprintGroundTruth {
  GroundTruth gt;                    // positives: overlap >= min_overlap
  std::vector<FootprintPair> pairs;  // every positive pair, by query then database index
};

// Positives by footprint overlap. A missing footprint (nullopt) has no positive and is never one.
// Throws OptionError unless min_overlap is in (0, 1].
FootprintGroundTruth BuildFootprintGroundTruth(const std::vector<std::optional<Polygon>>& db,
                                               const std::vector<std::optional<Polygon>>& queries,
                                               double min_overlap);

}  // namespace underloc::eval
