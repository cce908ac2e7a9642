#pragma once
/// JSON values for every `--json` of the client: nlohmann's ordered_json (Debian's
/// nlohmann-json3-dev), so keys print in the order they were written and strings are escaped
/// (control characters as \u00XX).
#include <nlohmann/json.hpp>

#include <string>
#include <utility>
#include <vector>

namespace pelletdem::client {

using JsonValue = nlohmann::ordered_json;

JsonValue jsonString(const std::string& s);
JsonValue jsonNumber(double v);  ///< null when not finite
JsonValue jsonBool(bool b);
JsonValue jsonNull();
JsonValue jsonList(std::vector<JsonValue> items);
JsonValue jsonObject(std::vector<std::pair<std::string, JsonValue>> fields);
/// Parses JSON text into a value (null if it is not JSON); keys keep the text's order.
JsonValue jsonParse(const std::string& text);
/// Serializes with 2-space indentation (pretty) or compact; invalid UTF-8 is replaced (U+FFFD).
std::string jsonText(const JsonValue& v, bool pretty = true);

}  // namespace pelletdem::client
