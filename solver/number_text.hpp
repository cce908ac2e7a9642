#pragma once
// A number in messages and reports, as `std::ostream << v` writes it (6 significant digits
// unless asked otherwise).

#include <sstream>
#include <string>

namespace pelletdem::solver {

inline std::string numberText(double v, int precision = 6) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

}  // namespace pelletdem::solver
