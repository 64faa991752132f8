#include "underloc/datasets/utm.h"

#include <GeographicLib/UTMUPS.hpp>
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

}  // namespace underloc::datasets
