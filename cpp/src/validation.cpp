#include "mmnav/validation.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace mmnav::validation {
std::string format_number(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

namespace {
std::string with_unit(const std::string& unit) { return unit.empty() ? "" : " [" + unit + "]"; }
}  // namespace

void fail(const std::string& message) { throw std::invalid_argument(message); }

void require_finite(const std::string& field, double value, const std::string& unit) {
  if (!std::isfinite(value)) fail(field + " must be finite" + with_unit(unit) + ", got " + format_number(value));
}

void require_positive(const std::string& field, double value, const std::string& unit) {
  if (!(value > 0.0) || !std::isfinite(value))
    fail(field + " must be > 0" + with_unit(unit) + ", got " + format_number(value));
}

void require_non_negative(const std::string& field, double value, const std::string& unit) {
  if (!(value >= 0.0) || !std::isfinite(value))
    fail(field + " must be >= 0" + with_unit(unit) + ", got " + format_number(value));
}

void require_in_range(const std::string& field, double value, double lo, double hi, const std::string& unit) {
  if (!(value >= lo && value <= hi))
    fail(field + " must be in [" + format_number(lo) + ", " + format_number(hi) + "]" + with_unit(unit) + ", got " + format_number(value));
}

void require_at_least(const std::string& field, long long value, long long lo) {
  if (value < lo) fail(field + " must be >= " + std::to_string(lo) + ", got " + std::to_string(value));
}

}  // namespace mmnav::validation
