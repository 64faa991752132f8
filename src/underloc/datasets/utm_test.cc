#include "underloc/datasets/utm.h"

#include <gtest/gtest.h>

#include "underloc/core/error.h"

namespace underloc::datasets {
namespace {

TEST(Utm, MarseilleKnownPoint) {
  // 43.2965 N, 5.3698 E → zone 31N, E 692230.469, N 4796468.507 (issue 4 reference point).
  const UtmZone z = StandardUtmZone(43.2965, 5.3698);
  EXPECT_EQ(z.ToString(), "31N");
  const UtmPoint p = LatLonToUtm(43.2965, 5.3698, z);
  EXPECT_NEAR(p.easting_m, 692230.469, 0.003);
  EXPECT_NEAR(p.northing_m, 4796468.507, 0.003);
}

TEST(Utm, ZoneStrings) {
  EXPECT_EQ(ParseUtmZone("52R").ToString(), "52N");  // band R (Okinawa) is north
  EXPECT_EQ(ParseUtmZone("55G").ToString(), "55S");  // band G (Tasmania) is south
  EXPECT_EQ(ParseUtmZone("31n").ToString(), "31N");
  EXPECT_EQ(ParseUtmZone("55S").ToString(), "55S");  // S = southern hemisphere
  EXPECT_EQ(ParseUtmZone("33north").ToString(), "33N");
  for (const char* bad : {"", "R", "0N", "61N", "52", "52I", "52Q7", "123N"}) {
    EXPECT_THROW(ParseUtmZone(bad), OptionError) << bad;
  }
  EXPECT_THROW(StandardUtmZone(85.0, 0.0), Error);
}

TEST(Utm, ForcedZoneAndHemisphere) {
  // Central meridian of zone 31 is 3° E: a point on it has easting 500 km.
  const UtmPoint c = LatLonToUtm(10.0, 3.0, ParseUtmZone("31N"));
  EXPECT_NEAR(c.easting_m, 500000.0, 1e-6);
  // Forcing the neighbouring zone 32 (central meridian 9° E) puts 5.37 E west of 500 km.
  const UtmPoint f = LatLonToUtm(43.2965, 5.3698, ParseUtmZone("32N"));
  EXPECT_LT(f.easting_m, 500000.0);
  // Just south of the equator in a northern zone: negative northing, continuous with the north.
  // 0.001° of latitude at the equator is 110.574 m, times the UTM scale 0.9996 = 110.530 m.
  const UtmPoint s = LatLonToUtm(-0.001, 3.0, ParseUtmZone("31N"));
  EXPECT_NEAR(s.northing_m, -110.530, 0.01);
  const UtmPoint s2 = LatLonToUtm(-0.001, 3.0, ParseUtmZone("31S"));
  EXPECT_NEAR(s2.northing_m, 1.0e7 - 110.530, 0.01);
}

TEST(Utm, InverseAndHaversine) {
  const UtmZone z = ParseUtmZone("52R");
  const UtmPoint u = LatLonToUtm(26.6698415752119, 127.865687244185, z);
  const LatLon back = UtmToLatLon(u.easting_m, u.northing_m, z);
  EXPECT_NEAR(back.lat_deg, 26.6698415752119, 1e-10);
  EXPECT_NEAR(back.lon_deg, 127.865687244185, 1e-10);
  // One degree of latitude on the 6 371 008.8 m sphere.
  EXPECT_NEAR(HaversineM({10.0, 20.0}, {11.0, 20.0}), 6371008.8 * 3.14159265358979323846 / 180,
              1e-6);
  EXPECT_DOUBLE_EQ(HaversineM({10.0, 20.0}, {10.0, 20.0}), 0.0);
  // Five metres east near Okinawa agree with UTM to a few millimetres.
  const LatLon east = UtmToLatLon(u.easting_m + 5.0, u.northing_m, z);
  EXPECT_NEAR(HaversineM(back, east), 5.0, 0.02);
}

}  // namespace
}  // namespace underloc::datasets
