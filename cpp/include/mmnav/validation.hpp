// Helpers for config validate() methods: each throws std::invalid_argument
// with a message of the form "<field> must be <bound> [<unit>], got <value>".
#pragma once

#include <string>

namespace mmnav::validation {

void require_positive(const std::string& field, double value, const std::string& unit);
void require_non_negative(const std::string& field, double value, const std::string& unit);
void require_finite(const std::string& field, double value, const std::string& unit);
/// lo <= value <= hi.
void require_in_range(const std::string& field, double value, double lo, double hi, const std::string& unit);
void require_at_least(const std::string& field, long long value, long long lo);
/// `v` with 10 significant digits, the form every validation message uses.
std::string format_number(double v);
/// Throws "<message>" as std::invalid_argument.
[[noreturn]] void fail(const std::string& message);

}  // namespace mmnav::validation
