#include "client/json.hpp"

#include <cmath>
#include <cstdint>

namespace pelletdem::client {

JsonValue jsonString(const std::string& s) { return JsonValue(s); }

JsonValue jsonNumber(double d) {
  if (!std::isfinite(d)) return jsonNull();
  // a whole number prints as one ("3", not "3.0"), as the table and status have always shown it
  if (std::abs(d) < 9007199254740992.0 && d == std::floor(d) && !(d == 0 && std::signbit(d)))
    return JsonValue(static_cast<std::int64_t>(d));
  return JsonValue(d);
}

JsonValue jsonBool(bool b) { return JsonValue(b); }

JsonValue jsonNull() { return JsonValue(nullptr); }

JsonValue jsonList(std::vector<JsonValue> items) {
  JsonValue v = JsonValue::array();
  for (auto& i : items) v.push_back(std::move(i));
  return v;
}

JsonValue jsonObject(std::vector<std::pair<std::string, JsonValue>> fields) {
  JsonValue v = JsonValue::object();
  for (auto& [k, x] : fields) v[k] = std::move(x);  // (a repeated key: the last value, in the first's place)
  return v;
}

JsonValue jsonParse(const std::string& text) {
  JsonValue v = JsonValue::parse(text, nullptr, false);
  return v.is_discarded() ? jsonNull() : v;
}

std::string jsonText(const JsonValue& v, bool pretty) {
  return v.dump(pretty ? 2 : -1, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
}

}  // namespace pelletdem::client
