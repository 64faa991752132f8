#include "underloc/datasets/utm.h"

#include <GeographicLib/UTMUPS.hpp>
#include <algorithm>
#include <cctype>
#include <cmath>

#include "underloc/core/error.h"

namespace underloc::datasets {

std::string UtmZone::ToString() const { return std::to_string(zone) + (north ? "N" : "S"); }

UtmZone ParseUtmZone(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
  std::string rest;
  for (char c : s.substr(i)) rest += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  const auto bad = [&]() {
    return OptionError("invalid UTM zone '" + std::string(s) +
                       "' (expected 1..60 followed by N/S or a band letter C-X, e.g. 52R)");
  };
  if (i == 0 || i > 2) throw bad();
  UtmZone z;
  z.zone = std::stoi(std::string(s.substr(0, i)));
  if (z.zone < 1 || z.zone > 60) throw bad();
  if (rest == "N" || rest == "NORTH") {
    z.north = true;
  } else if (rest == "S" || rest == "SOUTH") {
    z.north = false;
  } else if (rest.size() == 1 && rest[0] >= 'C' && rest[0] <= 'X' && rest[0] != 'I' &&
             rest[0] != 'O') {
    z.north = rest[0] >= 'N';
  } else {
    throw bad();
  }
  return z;
}

UtmZone StandardUtmZone(double lat_deg, double lon_deg) {
  if (!std::isfinite(lat_deg) || !std::isfinite(lon_deg) || lat_deg < -80.0 || lat_deg > 84.0) {
    throw Error("latitude/longitude outside UTM coverage: " + std::to_string(lat_deg) + ", " +
                std::to_string(lon_deg));
  }
  UtmZone z;
  z.zone = GeographicLib::UTMUPS::StandardZone(lat_deg, lon_deg);
  z.north = lat_deg >= 0.0;
  return z;
}

UtmPoint LatLonToUtm(double lat_deg, double lon_deg, const UtmZone& zone) {
  if (!std::isfinite(lat_deg) || !std::isfinite(lon_deg) || std::abs(lat_deg) > 90.0) {
    throw Error("invalid latitude/longitude: " + std::to_string(lat_deg) + ", " +
                std::to_string(lon_deg));
  }
  int out_zone = 0;
  bool northp = false;
  double x = 0, y = 0;
  try {
    GeographicLib::UTMUPS::Forward(lat_deg, lon_deg, out_zone, northp, x, y, zone.zone);
  } catch (const std::exception& e) {
    throw Error("UTM projection failed for " + std::to_string(lat_deg) + ", " +
                std::to_string(lon_deg) + " in zone " + zone.ToString() + ": " + e.what());
  }
  // GeographicLib picks the hemisphere from the latitude; re-express in the zone's hemisphere.
  if (northp && !zone.north) y += 1.0e7;
  if (!northp && zone.north) y -= 1.0e7;
  return {x, y};
}

LatLon UtmToLatLon(double easting_m, double northing_m, const UtmZone& zone) {
  if (!std::isfinite(easting_m) || !std::isfinite(northing_m)) {
    throw Error("invalid UTM easting/northing: " + std::to_string(easting_m) + ", " +
                std::to_string(northing_m));
  }
  LatLon out;
  try {
    GeographicLib::UTMUPS::Reverse(zone.zone, zone.north, easting_m, northing_m, out.lat_deg,
                                   out.lon_deg, /*mgrslimits=*/false);
  } catch (const std::exception& e) {
    throw Error("UTM inverse failed for " + std::to_string(easting_m) + ", " +
                std::to_string(northing_m) + " in zone " + zone.ToString() + ": " + e.what());
  }
  return out;
}

double HaversineM(const LatLon& a, const LatLon& b) {
  constexpr double kRadiusM = 6371008.8;
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  const double dlat = (b.lat_deg - a.lat_deg) * kDeg;
  const double dlon = (b.lon_deg - a.lon_deg) * kDeg;
  const double h = std::sin(dlat / 2) * std::sin(dlat / 2) +
                   std::cos(a.lat_deg * kDeg) * std::cos(b.lat_deg * kDeg) * std::sin(dlon / 2) *
                       std::sin(dlon / 2);
  return 2.0 * kRadiusM * std::asin(std::min(1.0, std::sqrt(h)));
}

}  // namespace underloc::datasets
