// deploy/ is correct by construction: no Docker engine or cluster runs
// here, so these tests read the Dockerfile, the Kubernetes manifests and
// the systemd unit and check that every path, script, image, port and flag
// they name exists, that they agree with each other (ports, probes, drain
// deadlines, selectors), that the image's runtime packages cover every
// library the server links, and that the flags each one passes start the
// server.
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/process.h"

namespace gestyle::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::Contains;
using ::testing::HasSubstr;
using ::testing::Not;
using json = nlohmann::json;
using namespace std::chrono_literals;

fs::path Source(const std::string& relative) {
  return fs::path(GESTYLE_SOURCE_DIR) / relative;
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Lines with backslash continuations joined; comment lines dropped.
std::vector<std::string> LogicalLines(const std::string& text) {
  std::vector<std::string> out;
  std::string current;
  for (absl::string_view raw : absl::StrSplit(text, '\n')) {
    absl::string_view line = absl::StripTrailingAsciiWhitespace(raw);
    const absl::string_view trimmed = absl::StripLeadingAsciiWhitespace(line);
    if (trimmed.empty() || trimmed[0] == '#') {
      if (!current.empty() && trimmed.empty()) {
        out.push_back(current);
        current.clear();
      }
      continue;
    }
    if (absl::ConsumeSuffix(&line, "\\")) {
      absl::StrAppend(&current, line, " ");
      continue;
    }
    absl::StrAppend(&current, line);
    out.push_back(current);
    current.clear();
  }
  if (!current.empty()) out.push_back(current);
  return out;
}

std::vector<std::string> Words(absl::string_view line) {
  return absl::StrSplit(line, ' ', absl::SkipWhitespace());
}

std::string FlagName(absl::string_view arg);

// Every flag `gestyle-server --help` lists, as FlagName spells it.
std::set<std::string> ServerFlags() {
  const ProcessResult r = RunProcess({GESTYLE_SERVER_BIN, "--help"}, 20s);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::set<std::string> names;
  const std::regex flag(R"(^\s+(?:-\w, )?(--[a-z][a-z0-9-]*))");
  for (absl::string_view line : absl::StrSplit(r.out, '\n')) {
    const std::string text(line);
    std::smatch m;
    if (std::regex_search(text, m, flag)) names.insert(FlagName(m[1].str()));
  }
  EXPECT_GT(names.size(), 20u) << r.out;
  return names;
}

// "--max-streams=4" -> "max_streams" (the server accepts dashes and
// underscores); "" for a word that is not a flag.
std::string FlagName(absl::string_view arg) {
  if (!absl::ConsumePrefix(&arg, "--")) return "";
  std::string name(arg.substr(0, arg.find('=')));
  std::replace(name.begin(), name.end(), '-', '_');
  return name;
}

std::string FlagValue(const std::vector<std::string>& args,
                      const std::string& name) {
  std::string value;
  for (const std::string& a : args) {
    if (FlagName(a) == name && a.find('=') != std::string::npos) {
      value = a.substr(a.find('=') + 1);
    }
  }
  return value;
}

int PortOf(absl::string_view address) {
  int port = -1;
  const size_t colon = address.rfind(':');
  if (colon == absl::string_view::npos ||
      !absl::SimpleAtoi(address.substr(colon + 1), &port)) {
    return -1;
  }
  return port;
}

// "20s", "1m", "500ms" -> seconds; -1 when unparsable.
double DurationSeconds(absl::string_view text) {
  double value = 0;
  for (const auto& [suffix, scale] :
       std::vector<std::pair<std::string, double>>{
           {"ms", 1e-3}, {"s", 1}, {"m", 60}, {"h", 3600}}) {
    absl::string_view number = text;
    if (absl::ConsumeSuffix(&number, suffix) &&
        absl::SimpleAtod(number, &value)) {
      return value * scale;
    }
  }
  return -1;
}

bool HaveYaml() { return !std::string(GESTYLE_YAML_PYTHON).empty(); }

// The documents of a YAML file (or YAML text), through PyYAML.
json YamlDocs(const fs::path& path) {
  const ProcessResult r = RunProcess(
      {GESTYLE_YAML_PYTHON, "-c",
       "import json, sys, yaml\n"
       "docs = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d is not "
       "None]\n"
       "json.dump(docs, sys.stdout)\n",
       path.string()},
      20s);
  EXPECT_EQ(r.exit_code, 0) << path << ": " << r.err;
  if (r.exit_code != 0) return json::array();
  return json::parse(r.out, nullptr, /*allow_exceptions=*/false);
}

json YamlText(const std::string& text) {
  const fs::path tmp =
      fs::temp_directory_path() /
      ("gestyle-deploy-test-" + std::to_string(getpid()) + ".yaml");
  std::ofstream(tmp) << text;
  json docs = YamlDocs(tmp);
  fs::remove(tmp);
  return docs;
}

// Starts the server with `args`, those of them a test machine must replace
// swapped for its own (free loopback ports, the random model, the bundled
// styles, a temporary bank directory; the server refuses a flag given
// twice), so every other flag name and value in `args` is parsed. Fails
// the test unless it starts and then drains cleanly on SIGTERM.
void ExpectServerStartsWith(const std::vector<std::string>& args) {
  const fs::path bank = fs::temp_directory_path() /
                        ("gestyle-deploy-bank-" + std::to_string(getpid()));
  const std::vector<std::string> replacements = {
      std::string("--listen=127.0.0.1:0"),
      std::string("--metrics-listen=127.0.0.1:0"),
      std::string("--health-listen=127.0.0.1:0"),
      std::string("--random-init=7"),
      "--styles-dir=" + (BundledDir() / "styles").string(),
      "--bank-dir=" + bank.string()};
  std::set<std::string> replaced = {"model"};  // --random-init instead
  for (const std::string& o : replacements) replaced.insert(FlagName(o));
  std::vector<std::string> argv = {GESTYLE_SERVER_BIN};
  for (const std::string& a : args) {
    if (!replaced.count(FlagName(a))) argv.push_back(a);
  }
  argv.insert(argv.end(), replacements.begin(), replacements.end());
  absl::StatusOr<std::unique_ptr<ServerProcess>> server =
      ServerProcess::Start(argv, 20s);
  ASSERT_TRUE(server.ok()) << server.status();
  (*server)->Signal(SIGTERM);
  absl::StatusOr<int> code = (*server)->WaitExit(20s);
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 0);
  std::error_code ignored;
  fs::remove_all(bank, ignored);
}

// ---------------------------------------------------------------- Docker

struct Dockerfile {
  std::vector<std::string> lines;
  std::vector<std::string> cmd;  // CMD's JSON array
  std::vector<int> exposed;
  std::string user;
};

Dockerfile ReadDockerfile() {
  Dockerfile d;
  d.lines = LogicalLines(ReadText(Source("deploy/Dockerfile")));
  for (const std::string& line : d.lines) {
    if (absl::StartsWith(line, "CMD ")) {
      const json cmd = json::parse(line.substr(4), nullptr, false);
      EXPECT_TRUE(cmd.is_array()) << line;
      if (cmd.is_array()) d.cmd = cmd.get<std::vector<std::string>>();
    } else if (absl::StartsWith(line, "EXPOSE ")) {
      for (const std::string& w : Words(line.substr(7))) {
        int port = 0;
        EXPECT_TRUE(absl::SimpleAtoi(w, &port)) << line;
        d.exposed.push_back(port);
      }
    } else if (absl::StartsWith(line, "USER ")) {
      d.user = line.substr(5);
    }
  }
  return d;
}

TEST(DockerfileTest, CopiesAndRunsOnlyWhatTheRepositoryHas) {
  const Dockerfile d = ReadDockerfile();
  int copies = 0;
  for (const std::string& line : d.lines) {
    std::vector<std::string> w = Words(line);
    if (w.empty()) continue;
    if (w[0] == "COPY") {
      ASSERT_GE(w.size(), 3u) << line;
      if (absl::StartsWith(w[1], "--from=")) continue;  // from the build stage
      for (size_t i = 1; i + 1 < w.size(); ++i) {
        if (w[i] == ".") continue;
        ++copies;
        if (w[i] == "models/default.safetensors") continue;  // next test
        EXPECT_TRUE(fs::exists(Source(w[i]))) << line;
      }
    }
    if (w[0] == "RUN") {
      for (const std::string& word : w) {
        if (absl::StartsWith(word, "scripts/")) {
          EXPECT_TRUE(fs::exists(Source(word))) << line;
        }
      }
    }
  }
  EXPECT_GE(copies, 4);
  // The same dependency script and release configure that CI runs.
  const std::string test_sh = ReadText(Source("scripts/test.sh"));
  const std::regex configure(
      R"(cmake -S \. -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DGESTYLE_WERROR=ON)");
  ASSERT_TRUE(std::regex_search(test_sh, configure))
      << "scripts/test.sh no longer has the release configure the image uses";
  bool deps = false, configured = false, built = false;
  for (const std::string& line : d.lines) {
    deps |= absl::StrContains(line, "RUN bash scripts/install-deps.sh");
    configured |= std::regex_search(line, configure);
    built |= absl::StrContains(line, "--target gestyle-server");
  }
  EXPECT_TRUE(deps);
  EXPECT_TRUE(configured);
  EXPECT_TRUE(built);
  EXPECT_THAT(ReadText(Source("server/CMakeLists.txt")),
              HasSubstr("add_executable(gestyle-server"));
  // The build context leaves build trees out.
  const std::string ignore = ReadText(Source(".dockerignore"));
  EXPECT_THAT(ignore, HasSubstr("build*/"));
  EXPECT_THAT(ignore, HasSubstr(".git/"));
}

TEST(DockerfileTest, ShipsTheModelTheServerDefaultsTo) {
  // The image copies the path the server's default --model names.
  const ProcessResult help = RunProcess({GESTYLE_SERVER_BIN, "--help"}, 20s);
  EXPECT_THAT(help.out,
              HasSubstr(Source("models/default.safetensors").string() + ")"));
  if (!fs::exists(Source("models/default.safetensors"))) {
    GTEST_SKIP() << "models/default.safetensors is not in the tree yet: "
                    "deploy/Dockerfile cannot build the image until the "
                    "default model is committed";
  }
  EXPECT_GT(fs::file_size(Source("models/default.safetensors")), 1000u);
}

TEST(DockerfileTest, CmdFlagsPortsAndUser) {
  const Dockerfile d = ReadDockerfile();
  const std::set<std::string> flags = ServerFlags();
  ASSERT_FALSE(d.cmd.empty());
  for (const std::string& arg : d.cmd) {
    EXPECT_THAT(flags, Contains(FlagName(arg))) << arg;
  }
  const std::set<int> exposed(d.exposed.begin(), d.exposed.end());
  for (const char* flag : {"listen", "metrics_listen", "health_listen"}) {
    const std::string address = FlagValue(d.cmd, flag);
    EXPECT_TRUE(absl::StartsWith(address, "0.0.0.0:")) << flag << address;
    EXPECT_THAT(exposed, Contains(PortOf(address))) << flag;
  }
  EXPECT_EQ(exposed.size(), 3u);
  // Numeric, so Kubernetes can verify runAsNonRoot; never root.
  const std::vector<std::string> ids = absl::StrSplit(d.user, ':');
  int uid = 0;
  ASSERT_TRUE(absl::SimpleAtoi(ids[0], &uid)) << d.user;
  EXPECT_GT(uid, 0);
  // Every path the CMD names is one the image creates or copies.
  const std::string text = ReadText(Source("deploy/Dockerfile"));
  for (const char* flag : {"model", "styles_dir", "bank_dir"}) {
    std::string path = FlagValue(d.cmd, flag);
    ASSERT_FALSE(path.empty()) << flag;
    EXPECT_THAT(text, HasSubstr(absl::StrCat(" ", path))) << flag;
  }
}

TEST(DockerfileTest, CmdFlagsStartTheServer) {
  ExpectServerStartsWith(ReadDockerfile().cmd);
}

// For each library path, dpkg's name for the package holding it (under
// its own path or the multiarch /usr/lib one: /lib is merged into /usr).
std::map<std::string, std::string> PackagesOf(
    const std::vector<std::string>& paths) {
  std::vector<std::string> argv = {"/usr/bin/dpkg", "-S"};
  std::map<std::string, std::string> alias;  // candidate -> library path
  for (const std::string& p : paths) {
    const std::string base = fs::path(p).filename().string();
    for (const std::string& c :
         {p, "/usr/lib/x86_64-linux-gnu/" + base,
          "/lib/x86_64-linux-gnu/" + base, "/lib64/" + base}) {
      if (alias.emplace(c, p).second) argv.push_back(c);
    }
  }
  // Exits 1 when some candidate is unknown; the others are still listed.
  const ProcessResult r = RunProcess(argv, 30s);
  std::map<std::string, std::string> out;
  for (absl::string_view line : absl::StrSplit(r.out, '\n')) {
    const size_t sep = line.find(": ");
    if (sep == absl::string_view::npos) continue;
    const std::string package(line.substr(0, line.find(':')));
    for (absl::string_view path : absl::StrSplit(line.substr(sep + 2), ", ")) {
      const auto it = alias.find(std::string(path));
      if (it != alias.end()) out.emplace(it->second, package);
    }
  }
  return out;
}

// The packages `roots` depend on, recursively (Depends and Pre-Depends of
// what is installed here), the roots included.
std::set<std::string> DependencyClosure(const std::vector<std::string>& roots) {
  std::set<std::string> seen;
  std::vector<std::string> level = roots;
  while (!level.empty()) {
    std::vector<std::string> argv = {
        "/usr/bin/dpkg-query", "-W",
        "-f=${Package}\t${Depends}, ${Pre-Depends}\n"};
    for (const std::string& p : level) {
      if (seen.insert(p).second) argv.push_back(p);
    }
    level.clear();
    if (argv.size() == 3) break;
    // Exits 1 for virtual or absent names; the installed ones are listed.
    const ProcessResult r = RunProcess(argv, 30s);
    for (absl::string_view line : absl::StrSplit(r.out, '\n')) {
      const size_t tab = line.find('\t');
      if (tab == absl::string_view::npos) continue;
      for (absl::string_view group :
           absl::StrSplit(line.substr(tab + 1), ',')) {
        for (absl::string_view alt : absl::StrSplit(group, '|')) {
          alt = absl::StripAsciiWhitespace(alt);
          alt = alt.substr(0, alt.find_first_of(" (:"));
          if (!alt.empty() && !seen.count(std::string(alt))) {
            level.emplace_back(alt);
          }
        }
      }
    }
  }
  return seen;
}

TEST(DockerfileTest, RuntimePackagesCoverEveryLinkedLibrary) {
  if (!fs::exists("/usr/bin/dpkg") || !fs::exists("/usr/bin/ldd")) {
    GTEST_SKIP() << "needs dpkg and ldd (a Debian host)";
  }
  std::vector<std::string> runtime;
  for (const std::string& line : ReadDockerfile().lines) {
    if (!absl::StrContains(line, "apt-get install")) continue;
    bool packages = false;
    for (const std::string& w : Words(line)) {
      if (w == "&&") packages = false;
      if (packages && w[0] != '-') runtime.push_back(w);
      if (w == "install") packages = true;
    }
  }
  ASSERT_THAT(runtime, Contains("libgrpc++1.51"));
  const std::set<std::string> closure = DependencyClosure(runtime);
  // What debian:12-slim has before any apt-get install.
  const std::set<std::string> base = {"libc6", "libgcc-s1", "libstdc++6",
                                      "zlib1g"};
  const ProcessResult ldd =
      RunProcess({"/usr/bin/ldd", GESTYLE_SERVER_BIN}, 20s);
  ASSERT_EQ(ldd.exit_code, 0) << ldd.err;
  std::vector<std::string> paths;
  for (absl::string_view line : absl::StrSplit(ldd.out, '\n')) {
    std::vector<std::string> w = Words(line);
    if (w.size() >= 3 && w[1] == "=>") {
      ASSERT_NE(w[2], "not") << "unresolved library: " << line;
      paths.push_back(w[2]);
    } else if (w.size() == 2 && absl::StartsWith(w[0], "/")) {
      paths.push_back(w[0]);  // the dynamic loader
    }                         // else linux-vdso
  }
  const std::map<std::string, std::string> packages = PackagesOf(paths);
  int libraries = 0;
  for (const std::string& path : paths) {
    const auto found = packages.find(path);
    ASSERT_NE(found, packages.end()) << "no package holds " << path;
    const std::string& package = found->second;
    // Sanitizer runtimes belong to instrumented test builds only.
    if (absl::StartsWith(package, "libasan") ||
        absl::StartsWith(package, "libubsan") ||
        absl::StartsWith(package, "liblsan")) {
      continue;
    }
    ++libraries;
    EXPECT_TRUE(closure.count(package) > 0 || base.count(package) > 0)
        << path << " comes from " << package
        << ", which the runtime stage does not install";
  }
  EXPECT_GT(libraries, 10);
}

// ------------------------------------------------------------ Kubernetes

class ManifestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!HaveYaml()) {
      GTEST_SKIP() << "no python3 with PyYAML (apt-get install python3-yaml)";
    }
    for (const auto& e :
         fs::recursive_directory_iterator(Source("deploy/k8s"))) {
      if (e.path().extension() != ".yaml") continue;
      const json docs = YamlDocs(e.path());
      ASSERT_TRUE(docs.is_array()) << e.path();
      for (const json& d : docs) {
        files_[e.path().lexically_relative(Source("deploy/k8s")).string()]
            .push_back(d);
      }
    }
    ASSERT_FALSE(files_.empty());
  }

  // The one object of `kind` named `name` in the directory, or null.
  const json& Get(const std::string& kind, const std::string& name) const {
    static const json kNull;
    for (const auto& [file, docs] : files_) {
      for (const json& d : docs) {
        if (d.value("kind", "") == kind &&
            d.value("/metadata/name"_json_pointer, std::string()) == name) {
          return d;
        }
      }
    }
    ADD_FAILURE() << "no " << kind << " " << name;
    return kNull;
  }

  const json& Deployment() const { return Get("Deployment", "gestyle-server"); }
  const json& Container() const {
    return Deployment()
        .at("spec")
        .at("template")
        .at("spec")
        .at("containers")
        .at(0);
  }
  std::map<std::string, std::string> Config() const {
    return Get("ConfigMap", "gestyle-server-config")
        .at("data")
        .get<std::map<std::string, std::string>>();
  }
  // The container's args with the ConfigMap's values substituted, the way
  // the kubelet expands $(VAR).
  std::vector<std::string> ExpandedArgs() const {
    const std::map<std::string, std::string> config = Config();
    std::vector<std::string> out;
    const std::regex var(R"(\$\((\w+)\))");
    for (const json& a : Container().at("args")) {
      const std::string arg = a.get<std::string>();
      std::string expanded;
      std::sregex_iterator it(arg.begin(), arg.end(), var), end;
      size_t at = 0;
      for (; it != end; ++it) {
        expanded += arg.substr(at, it->position() - at);
        const auto found = config.find((*it)[1]);
        expanded += found != config.end() ? found->second : it->str();
        at = it->position() + it->length();
      }
      out.push_back(expanded + arg.substr(at));
    }
    return out;
  }
  int ContainerPort(const std::string& name) const {
    for (const json& p : Container().at("ports")) {
      if (p.at("name") == name) return p.at("containerPort");
    }
    return -1;
  }
  static bool Selects(const json& selector, const json& labels) {
    if (!selector.is_object() || selector.empty()) return false;
    for (const auto& [k, v] : selector.items()) {
      if (!labels.contains(k) || labels[k] != v) return false;
    }
    return true;
  }

  std::map<std::string, std::vector<json>> files_;
};

TEST_F(ManifestTest, EveryDocumentIsAKubernetesObjectOrKnownValues) {
  int objects = 0;
  for (const auto& [file, docs] : files_) {
    for (const json& d : docs) {
      SCOPED_TRACE(file);
      if (file == "monitoring/prometheus-adapter-values.yaml") {
        EXPECT_TRUE(d.contains("rules"));
        continue;
      }
      ASSERT_TRUE(d.is_object());
      EXPECT_TRUE(d.contains("apiVersion"));
      ASSERT_TRUE(d.contains("kind"));
      if (d.at("kind") == "Kustomization") {
        for (const json& r : d.at("resources")) {
          EXPECT_TRUE(
              fs::exists(Source("deploy/k8s") / fs::path(file).parent_path() /
                         r.get<std::string>()))
              << r;
        }
        continue;
      }
      EXPECT_FALSE(
          d.value("/metadata/name"_json_pointer, std::string()).empty());
      ++objects;
    }
  }
  EXPECT_GE(objects, 10);
}

TEST_F(ManifestTest, ArgsAreServerFlagsFedByTheConfigMap) {
  const std::set<std::string> flags = ServerFlags();
  const std::map<std::string, std::string> config = Config();
  std::set<std::string> used;
  const std::regex var(R"(\$\((\w+)\))");
  for (const json& a : Container().at("args")) {
    const std::string arg = a.get<std::string>();
    EXPECT_THAT(flags, Contains(FlagName(arg))) << arg;
    for (std::sregex_iterator it(arg.begin(), arg.end(), var), end; it != end;
         ++it) {
      EXPECT_TRUE(config.count((*it)[1])) << arg << " names no ConfigMap key";
      used.insert((*it)[1]);
    }
  }
  for (const auto& [key, value] : config) {
    EXPECT_TRUE(used.count(key)) << key << " is passed to no flag";
  }
  EXPECT_EQ(Container().at("envFrom").at(0).at("configMapRef").at("name"),
            "gestyle-server-config");
}

TEST_F(ManifestTest, ArgsStartTheServer) {
  ExpectServerStartsWith(ExpandedArgs());
}

TEST_F(ManifestTest, PortsProbesAndDrainAgree) {
  const std::vector<std::string> args = ExpandedArgs();
  const int grpc = ContainerPort("grpc");
  const int metrics = ContainerPort("metrics");
  const int health = ContainerPort("health");
  EXPECT_EQ(PortOf(FlagValue(args, "listen")), grpc);
  EXPECT_EQ(PortOf(FlagValue(args, "metrics_listen")), metrics);
  EXPECT_EQ(PortOf(FlagValue(args, "health_listen")), health);
  const Dockerfile docker = ReadDockerfile();
  for (int port : {grpc, metrics, health}) {
    EXPECT_THAT(docker.exposed, Contains(port));
  }
  // Native gRPC probes on the plaintext health port, TLS or not.
  for (const char* probe :
       {"startupProbe", "readinessProbe", "livenessProbe"}) {
    ASSERT_TRUE(Container().contains(probe)) << probe;
    EXPECT_EQ(Container().at(probe).at("grpc").at("port"), health) << probe;
  }
  // A drain (NOT_SERVING) must not look like a dead process.
  const json& live = Container().at("livenessProbe");
  const double drain = DurationSeconds(FlagValue(args, "drain_timeout"));
  ASSERT_GT(drain, 0);
  EXPECT_GT(live.at("periodSeconds").get<int>() *
                live.at("failureThreshold").get<int>(),
            drain);
  // preStop sleep, then the drain, then the server's 1 s shutdown, all
  // before the kubelet's SIGKILL.
  const std::vector<std::string> pre_stop =
      Container().at("lifecycle").at("preStop").at("exec").at("command");
  ASSERT_EQ(pre_stop.size(), 2u);
  EXPECT_EQ(pre_stop[0], "/bin/sleep");
  double sleep = 0;
  ASSERT_TRUE(absl::SimpleAtod(pre_stop[1], &sleep));
  const json& pod = Deployment().at("spec").at("template").at("spec");
  EXPECT_GT(pod.at("terminationGracePeriodSeconds").get<double>(),
            sleep + drain + 1);
  EXPECT_EQ(pod.at("securityContext").at("runAsUser").get<int>(),
            std::stoi(docker.user.substr(0, docker.user.find(':'))));
  EXPECT_EQ(Deployment()
                .at("spec")
                .at("template")
                .at("metadata")
                .at("annotations")
                .at("prometheus.io/port"),
            std::to_string(metrics));
  for (const char* r : {"requests", "limits"}) {
    EXPECT_TRUE(Container().at("resources").at(r).contains("cpu")) << r;
    EXPECT_TRUE(Container().at("resources").at(r).contains("memory")) << r;
  }
  // Paths the args name exist in the image.
  const std::string dockerfile = ReadText(Source("deploy/Dockerfile"));
  for (const char* flag : {"model", "styles_dir", "bank_dir"}) {
    EXPECT_THAT(dockerfile, HasSubstr(absl::StrCat(" ", FlagValue(args, flag))))
        << flag;
  }
}

TEST_F(ManifestTest, ImagesAreTheOnesBuiltOrPinned) {
  // gestyle-server is what deploy/Dockerfile builds (its usage line), and
  // the kustomization retags it.
  const std::string image = Container().at("image");
  const std::string name = image.substr(0, image.find(':'));
  EXPECT_EQ(name, "gestyle-server");
  EXPECT_THAT(ReadText(Source("deploy/Dockerfile")),
              HasSubstr("-t " + image + " ."));
  bool retagged = false;
  for (const json& d : files_.at("kustomization.yaml")) {
    for (const json& i : d.value("images", json::array())) {
      retagged |= i.at("name") == name;
    }
  }
  EXPECT_TRUE(retagged);
  // Every other image is pinned to a release, never :latest.
  for (const auto& [file, docs] : files_) {
    for (const json& d : docs) {
      if (d.value("kind", "") != "Deployment") continue;
      for (const json& c :
           d.at("spec").at("template").at("spec").at("containers")) {
        const std::string img = c.at("image");
        const std::string tag = img.substr(img.rfind(':') + 1);
        EXPECT_NE(img.find(':'), std::string::npos) << img;
        EXPECT_NE(tag, "latest") << img;
        EXPECT_TRUE(std::regex_search(tag, std::regex(R"(\d+\.\d+)"))) << img;
      }
    }
  }
}

TEST_F(ManifestTest, ServiceHpaAndPdbSelectTheDeployment) {
  const json& labels =
      Deployment().at("spec").at("template").at("metadata").at("labels");
  EXPECT_TRUE(Selects(Deployment().at("spec").at("selector").at("matchLabels"),
                      labels));
  const json& service = Get("Service", "gestyle-server");
  EXPECT_EQ(service.at("spec").at("clusterIP"), "None");  // headless
  EXPECT_TRUE(Selects(service.at("spec").at("selector"), labels));
  for (const json& p : service.at("spec").at("ports")) {
    EXPECT_GT(ContainerPort(p.at("targetPort")), 0) << p.dump();
    EXPECT_EQ(p.at("port"), ContainerPort(p.at("targetPort"))) << p.dump();
  }
  const json& hpa = Get("HorizontalPodAutoscaler", "gestyle-server");
  EXPECT_EQ(hpa.at("spec").at("scaleTargetRef").at("kind"), "Deployment");
  EXPECT_EQ(hpa.at("spec").at("scaleTargetRef").at("name"), "gestyle-server");
  const std::string metric =
      hpa.at("spec").at("metrics").at(0).at("pods").at("metric").at("name");
  EXPECT_EQ(metric, "gestyle_active_streams");
  // The server exports it, and the adapter rules serve it.
  EXPECT_THAT(ReadText(Source("server/metrics.cc")),
              HasSubstr("\"" + metric + "\""));
  EXPECT_THAT(
      files_.at("monitoring/prometheus-adapter-values.yaml").at(0).dump(),
      HasSubstr(metric));
  EXPECT_LE(hpa.at("spec").at("minReplicas").get<int>(),
            hpa.at("spec").at("maxReplicas").get<int>());
  const json& pdb = Get("PodDisruptionBudget", "gestyle-server");
  EXPECT_TRUE(Selects(pdb.at("spec").at("selector").at("matchLabels"), labels));
  EXPECT_EQ(Get("ServiceMonitor", "gestyle-server")
                .at("spec")
                .at("endpoints")
                .at(0)
                .at("port"),
            "metrics");
}

// The value column of the row of deploy/README.md's derived sizing table
// whose first column starts with `setting` ("" when there is none).
std::string SizingValue(const std::string& setting) {
  const std::string readme = ReadText(Source("deploy/README.md"));
  for (absl::string_view line : absl::StrSplit(readme, '\n')) {
    std::vector<std::string> cells = absl::StrSplit(line, '|');
    if (cells.size() < 4) continue;
    const std::string key(absl::StripAsciiWhitespace(cells[1]));
    if (absl::StartsWith(key, setting)) {
      return std::string(absl::StripAsciiWhitespace(cells[2]));
    }
  }
  return "";
}

// Issue 29 item 13: the HPA target, the ConfigMap's --max-streams and the
// pod's requests and limits said three different things. They are read
// from one table, derived from one measured sweep.
TEST_F(ManifestTest, SizingComesFromTheReadmesTable) {
  const std::string max_streams = SizingValue("`GESTYLE_MAX_STREAMS`");
  const std::string target = SizingValue("HPA target");
  ASSERT_FALSE(max_streams.empty());
  ASSERT_FALSE(target.empty());
  EXPECT_EQ(Config().at("GESTYLE_MAX_STREAMS"), max_streams);
  const json& hpa = Get("HorizontalPodAutoscaler", "gestyle-server");
  EXPECT_EQ(hpa.at("spec")
                .at("metrics")
                .at(0)
                .at("pods")
                .at("target")
                .at("averageValue")
                .get<std::string>(),
            target);
  EXPECT_LT(std::stoi(target), std::stoi(max_streams));
  const json& resources = Container().at("resources");
  EXPECT_EQ(resources.at("requests").at("memory"),
            SizingValue("memory request"));
  EXPECT_EQ(resources.at("limits").at("memory"), SizingValue("memory limit"));
  EXPECT_EQ(resources.at("requests").at("cpu"), SizingValue("cpu"));
  EXPECT_EQ(resources.at("limits").at("cpu"), SizingValue("cpu"));
  EXPECT_EQ(Config().at("GESTYLE_WORKERS"), SizingValue("`GESTYLE_WORKERS`"));
}

TEST_F(ManifestTest, EnvoyHashesTheStyleHeaderOntoTheHeadlessService) {
  const json& cm = Get("ConfigMap", "gestyle-envoy-config");
  const json envoy = YamlText(cm.at("data").at("envoy.yaml"));
  ASSERT_EQ(envoy.size(), 1u);
  const json& cluster = envoy.at(0).at("static_resources").at("clusters").at(0);
  EXPECT_EQ(cluster.at("lb_policy"), "RING_HASH");
  EXPECT_EQ(cluster.at("type"), "STRICT_DNS");
  const json& endpoint = cluster.at("load_assignment")
                             .at("endpoints")
                             .at(0)
                             .at("lb_endpoints")
                             .at(0)
                             .at("endpoint");
  EXPECT_EQ(endpoint.at("address").at("socket_address").at("address"),
            "gestyle-server");
  EXPECT_EQ(endpoint.at("address").at("socket_address").at("port_value"),
            ContainerPort("grpc"));
  EXPECT_EQ(endpoint.at("health_check_config").at("port_value"),
            ContainerPort("health"));
  const json& hcm = envoy.at(0)
                        .at("static_resources")
                        .at("listeners")
                        .at(0)
                        .at("filter_chains")
                        .at(0)
                        .at("filters")
                        .at(0)
                        .at("typed_config");
  const json& route = hcm.at("route_config")
                          .at("virtual_hosts")
                          .at(0)
                          .at("routes")
                          .at(0)
                          .at("route");
  EXPECT_EQ(route.at("cluster"), cluster.at("name"));
  EXPECT_EQ(route.at("timeout"), "0s");  // streams have no deadline here
  const std::string header =
      route.at("hash_policy").at(0).at("header").at("header_name");
  // The header both clients send.
  EXPECT_THAT(ReadText(Source("client/rpc.h")),
              HasSubstr("\"" + header + "\""));
  EXPECT_THAT(ReadText(Source("client/python/gestyle/rpc.py")),
              HasSubstr("\"" + header + "\""));
  const json& deployment = Get("Deployment", "gestyle-envoy");
  EXPECT_EQ(deployment.at("spec")
                .at("template")
                .at("spec")
                .at("volumes")
                .at(0)
                .at("configMap")
                .at("name"),
            "gestyle-envoy-config");
  EXPECT_EQ(envoy.at(0)
                .at("static_resources")
                .at("listeners")
                .at(0)
                .at("address")
                .at("socket_address")
                .at("port_value"),
            deployment.at("spec")
                .at("template")
                .at("spec")
                .at("containers")
                .at(0)
                .at("ports")
                .at(0)
                .at("containerPort"));
}

TEST_F(ManifestTest, KustomizeRendersBothDirectories) {
  if (!fs::exists("/usr/bin/kubectl") &&
      !fs::exists("/usr/local/bin/kubectl")) {
    GTEST_SKIP() << "no kubectl to render the kustomizations";
  }
  const std::string kubectl = fs::exists("/usr/bin/kubectl")
                                  ? "/usr/bin/kubectl"
                                  : "/usr/local/bin/kubectl";
  for (const char* dir : {"deploy/k8s", "deploy/k8s/envoy"}) {
    const ProcessResult r =
        RunProcess({kubectl, "kustomize", Source(dir).string()}, 30s);
    EXPECT_EQ(r.exit_code, 0) << dir << ": " << r.err;
    EXPECT_THAT(r.out, HasSubstr("kind: Deployment")) << dir;
  }
}

// --------------------------------------------------------------- systemd

struct Unit {
  std::map<std::string, std::string> service;      // last value of each key
  std::map<std::string, std::string> environment;  // Environment=NAME=VALUE
  std::vector<std::string> exec_start;  // ${NAME} expanded from environment
};

Unit ReadUnit() {
  Unit u;
  std::string section;
  for (const std::string& line : LogicalLines(
           ReadText(Source("deploy/systemd/gestyle-server.service")))) {
    if (line.front() == '[') {
      section = line;
      continue;
    }
    const size_t eq = line.find('=');
    if (section != "[Service]" || eq == std::string::npos) continue;
    u.service[line.substr(0, eq)] = line.substr(eq + 1);
    if (line.substr(0, eq) == "Environment") {
      const std::string assignment = line.substr(eq + 1);
      const size_t inner = assignment.find('=');
      if (inner != std::string::npos) {
        u.environment[assignment.substr(0, inner)] =
            assignment.substr(inner + 1);
      }
    }
    if (line.substr(0, eq) == "ExecStart")
      u.exec_start = Words(line.substr(eq + 1));
  }
  const std::regex var(R"(\$\{(\w+)\})");
  for (std::string& word : u.exec_start) {
    std::smatch m;
    while (std::regex_search(word, m, var)) {
      EXPECT_TRUE(u.environment.count(m[1].str()))
          << word << ": no Environment=" << m[1].str() << " in the unit";
      word.replace(m.position(0), m.length(0), u.environment[m[1].str()]);
    }
  }
  return u;
}

TEST(SystemdTest, UnitRunsTheServerAndLeavesRoomForTheDrain) {
  const Unit u = ReadUnit();
  ASSERT_FALSE(u.exec_start.empty());
  EXPECT_EQ(u.exec_start[0], "/usr/local/bin/gestyle-server");
  const std::set<std::string> flags = ServerFlags();
  std::vector<std::string> args;
  for (size_t i = 1; i < u.exec_start.size(); ++i) {
    if (u.exec_start[i] == "$GESTYLE_ARGS") continue;  // the operator's own
    EXPECT_THAT(flags, Contains(FlagName(u.exec_start[i]))) << u.exec_start[i];
    args.push_back(u.exec_start[i]);
  }
  const double drain = DurationSeconds(FlagValue(args, "drain_timeout"));
  ASSERT_GT(drain, 0);
  EXPECT_GT(DurationSeconds(u.service.at("TimeoutStopSec") + "s"), drain + 1);
  EXPECT_EQ(u.service.at("KillSignal"), "SIGTERM");
  EXPECT_EQ(u.service.at("Restart"), "on-failure");
  EXPECT_TRUE(u.service.count("User") || u.service.at("DynamicUser") == "yes");
  EXPECT_EQ(u.service.at("NoNewPrivileges"), "yes");
  EXPECT_EQ(u.service.at("ProtectSystem"), "strict");
  // The bank directory is the unit's state directory, the one place it may
  // write under ProtectSystem=strict.
  const std::string bank = FlagValue(args, "bank_dir");
  EXPECT_TRUE(absl::StartsWith(bank, "/var/lib/gestyle")) << bank;
  EXPECT_THAT(u.service.at("StateDirectory"), HasSubstr("gestyle"));
  ExpectServerStartsWith(args);
}

TEST(SystemdTest, SystemdAnalyzeAcceptsTheUnit) {
  if (!fs::exists("/usr/bin/systemd-analyze")) {
    GTEST_SKIP() << "no systemd-analyze";
  }
  // Verify against the built server (the unit names the installed path).
  const fs::path dir =
      fs::temp_directory_path() / ("gestyle-unit-" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::string unit = ReadText(Source("deploy/systemd/gestyle-server.service"));
  const std::string installed = "/usr/local/bin/gestyle-server";
  unit.replace(unit.find("ExecStart=" + installed) + 10, installed.size(),
               GESTYLE_SERVER_BIN);
  std::ofstream(dir / "gestyle-server.service") << unit;
  const ProcessResult r =
      RunProcess({"/usr/bin/systemd-analyze", "verify",
                  (dir / "gestyle-server.service").string()},
                 30s);
  fs::remove_all(dir);
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_THAT(r.err, Not(HasSubstr("gestyle-server.service:")));
}

}  // namespace
}  // namespace gestyle::testing
