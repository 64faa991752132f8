#pragma once
// WGS84 latitude/longitude → UTM (GeographicLib), one zone per dataset.
//
// Zone strings: "<1..60><letter>". The letters N and S are hemispheres (as in GeographicLib);
// any other latitude-band letter C–X (MGRS style, e.g. "52R" for Okinawa) gives the hemisphere of
// its band (C–M south, P–X north). "31north"/"31south" are accepted too. Note that the band
// letters N and S therefore read as hemispheres: band S (32–40° N) must be written "33north".
#include <optional>
#include <string>
#include <string_view>

namespace underloc::datasets {

struct UtmZone {
  int zone = 0;                  // 1..60
  bool north = true;             // hemisphere
  std::string ToString() const;  // "31N" / "52S"
};

// Parses a zone string; throws underloc::OptionError naming the string when invalid.
UtmZone ParseUtmZone(std::string_view s);
// The standard zone of a point (GeographicLib's StandardZone, with the Norway/Svalbard rules).
// Throws when latitude is outside UTM's [−80°, 84°] or the values are not finite.
UtmZone StandardUtmZone(double lat_deg, double lon_deg);

struct UtmPoint {
  double easting_m = 0.0;
  double northing_m = 0.0;
};
// Projects into `zone` (forced, even if the point lies in a neighbouring zone; northing uses the
// zone's hemisphere, so it may be negative or > 10 000 km near the equator).
UtmPoint LatLonToUtm(double lat_deg, double lon_deg, const UtmZone& zone);

struct LatLon {
  double lat_deg = 0.0;
  double lon_deg = 0.0;
};
// Inverse of LatLonToUtm in the same zone (exact to well below a millimetre). Throws Error when
// the easting/northing are not finite or far outside the zone.
LatLon UtmToLatLon(double easting_m, double northing_m, const UtmZone& zone);

// Great-circle distance in metres on a sphere of radius 6 371 008.8 m (the mean Earth radius
// that Python's `haversine` package uses).
double HaversineM(const LatLon& a, const LatLon& b);

}  // namespace underloc::datasets
