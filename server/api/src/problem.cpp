#include "problem.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

namespace agv::server {

HttpResponse problemJson(int status, const std::string& title, const std::string& detail, const std::string& field) {
  json j = {{"type", "about:blank"}, {"title", title}, {"status", status}, {"detail", detail}};
  if (!field.empty()) j["field"] = field;
  HttpResponse r;
  r.status = status;
  r.content_type = "application/problem+json";
  r.body = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}

HttpResponse problem(const Problem& p) { return problemJson(p.status, p.title, p.detail, p.field); }

Problem badRequest(const std::string& detail, const std::string& field) { return {400, "Bad Request", detail, field}; }
Problem invalid(const std::string& detail, const std::string& field) { return {422, "Unprocessable Entity", detail, field}; }
Problem notFound(const std::string& detail) { return {404, "Not Found", detail, {}}; }
Problem conflict(const std::string& detail, const std::string& field) { return {409, "Conflict", detail, field}; }

HttpResponse ok(const json& body, int status) {
  HttpResponse r;
  r.status = status;
  r.body = body.dump();
  return r;
}

HttpResponse noContent() {
  HttpResponse r;
  r.status = 204;
  return r;
}

json parseBody(const HttpRequest& req) {
  if (req.body.empty()) throw badRequest("the request has no body; expected a JSON object");
  json j = json::parse(req.body, nullptr, false);
  if (j.is_discarded()) throw badRequest("the body is not valid JSON");
  if (!j.is_object()) throw badRequest("the body must be a JSON object");
  return j;
}

double number(const json& j, const std::string& key, const std::string& where) {
  if (!j.contains(key)) throw invalid("missing field '" + key + "'", where + key);
  if (!j[key].is_number()) throw invalid("'" + key + "' must be a number", where + key);
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) throw invalid("'" + key + "' must be finite", where + key);
  return v;
}

std::string urlDecode(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else if (s[i] == '+') {
      out += ' ';
    } else {
      out += s[i];
    }
  }
  return out;
}

std::map<std::string, std::string> parseQuery(const std::string& target) {
  std::map<std::string, std::string> q;
  const auto pos = target.find('?');
  if (pos == std::string::npos) return q;
  std::stringstream ss(target.substr(pos + 1));
  std::string item;
  while (std::getline(ss, item, '&')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos) {
      q[urlDecode(item)] = "";
    } else {
      q[urlDecode(item.substr(0, eq))] = urlDecode(item.substr(eq + 1));
    }
  }
  return q;
}

std::optional<std::int64_t> parseId(const std::string& s) {
  if (s.empty() || s.size() > 18 || !std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return std::nullopt;
  }
  return std::stoll(s);
}

std::optional<std::string> base64Decode(const std::string& in) {
  std::string out;
  int value = 0, bits = -8;
  for (unsigned char c : in) {
    int d;
    if (c >= 'A' && c <= 'Z') {
      d = c - 'A';
    } else if (c >= 'a' && c <= 'z') {
      d = c - 'a' + 26;
    } else if (c >= '0' && c <= '9') {
      d = c - '0' + 52;
    } else if (c == '+') {
      d = 62;
    } else if (c == '/') {
      d = 63;
    } else if (c == '=' || c == '\n' || c == '\r') {
      continue;
    } else {
      return std::nullopt;
    }
    value = ((value << 6) | d) & 0xFFFFFF;  // only the bits not yet written out matter
    bits += 6;
    if (bits >= 0) {
      out.push_back(static_cast<char>((value >> bits) & 0xFF));
      bits -= 8;
    }
  }
  return out;
}

}  // namespace agv::server
