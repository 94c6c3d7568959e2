#include "endpoints.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

TEST(SplitServerSpecTest, SplitsListsAndKeepsTargetUrisWhole) {
  struct Case {
    std::string spec;
    std::vector<std::string> want;
  };
  const Case cases[] = {
      {"127.0.0.1:50051", {"127.0.0.1:50051"}},
      {"a:1,b:2,c:3", {"a:1", "b:2", "c:3"}},
      {" a:1 , b:2 ", {"a:1", "b:2"}},
      {"[::1]:50051,host.svc:7", {"[::1]:50051", "host.svc:7"}},
      {"dns:///gestyle.default.svc:50051",
       {"dns:///gestyle.default.svc:50051"}},
      {"ipv4:10.0.0.1:50051,10.0.0.2:50051",
       {"ipv4:10.0.0.1:50051,10.0.0.2:50051"}},
      {"unix:/run/gestyle.sock", {"unix:/run/gestyle.sock"}},
      {"dns:50051", {"dns:50051"}},  // a scheme wins over a host "dns"
  };
  for (const Case& c : cases) {
    absl::StatusOr<std::vector<std::string>> got = SplitServerSpec(c.spec);
    ASSERT_TRUE(got.ok()) << c.spec << ": " << got.status();
    EXPECT_EQ(*got, c.want) << c.spec;
  }
  for (const char* bad : {"", "  ", "a:1,,b:2", "a:1,"}) {
    absl::StatusOr<std::vector<std::string>> got = SplitServerSpec(bad);
    EXPECT_EQ(got.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_THAT(got.status().message(), HasSubstr("--server")) << bad;
  }
}

class ConnectFlagsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("gestyle-endpoints-test-" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Write(const std::string& name, const std::string& text) {
    const std::filesystem::path p = dir_ / name;
    std::ofstream(p) << text;
    return p.string();
  }

  absl::StatusOr<ConnectOptions> Parse(std::vector<std::string> words) {
    words_.push_back(std::move(words));
    ptrs_.emplace_back();
    for (std::string& w : words_.back()) ptrs_.back().push_back(w.data());
    absl::StatusOr<options::Values> flags =
        options::Command("gestyle-client test", "", ConnectionFlagSpecs())
            .Parse(ptrs_.back());
    if (!flags.ok()) return flags.status();
    return ConnectOptionsFromFlags(*flags);
  }

  std::filesystem::path dir_;
  std::vector<std::vector<std::string>> words_;
  std::vector<std::vector<char*>> ptrs_;
};

TEST_F(ConnectFlagsTest, ReadsCredentialsAndTheToken) {
  const std::string ca = Write("ca.pem", "CA PEM");
  const std::string cert = Write("c.pem", "CERT PEM");
  const std::string key = Write("c.key", "KEY PEM");
  const std::string token = Write("token", "  s3cret\n");
  absl::StatusOr<ConnectOptions> o = Parse(
      {"--server", "a:1,b:2", "--tls-ca", ca, "--tls-cert", cert, "--tls-key",
       key, "--tls-server-name", "gestyle", "--auth-token-file", token});
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->server, "a:1,b:2");
  EXPECT_EQ(o->tls_ca, "CA PEM");
  EXPECT_EQ(o->tls_cert, "CERT PEM");
  EXPECT_EQ(o->tls_key, "KEY PEM");
  EXPECT_EQ(o->tls_server_name, "gestyle");
  EXPECT_EQ(o->auth_token, "s3cret");

  absl::StatusOr<ConnectOptions> plain = Parse({"--auth-token", "t"});
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_EQ(plain->server, "127.0.0.1:50051");
  EXPECT_TRUE(plain->tls_ca.empty());
  EXPECT_EQ(plain->auth_token, "t");
}

TEST_F(ConnectFlagsTest, RefusesInconsistentOptionsNamingThem) {
  const std::string pem = Write("x.pem", "PEM");
  const std::string empty = Write("empty", "\n");
  struct Case {
    std::vector<std::string> words;
    std::string message;
  };
  const Case cases[] = {
      {{"--tls-ca", pem, "--tls-cert", pem}, "--tls-cert and --tls-key"},
      {{"--tls-ca", pem, "--tls-key", pem}, "--tls-cert and --tls-key"},
      {{"--tls-cert", pem, "--tls-key", pem}, "need --tls-ca"},
      {{"--tls-server-name", "x"}, "need --tls-ca"},
      {{"--auth-token", "a", "--auth-token-file", pem}, "at most one"},
      {{"--auth-token", " "}, "--auth-token is empty"},
      {{"--auth-token-file", empty}, "holds no token"},
      {{"--tls-ca", (dir_ / "missing.pem").string()}, "--tls-ca: "},
  };
  for (const Case& c : cases) {
    absl::StatusOr<ConnectOptions> o = Parse(c.words);
    EXPECT_FALSE(o.ok()) << c.words[0];
    EXPECT_THAT(o.status().message(), HasSubstr(c.message)) << c.words[0];
  }
}

TEST(WithConnectionFlagsTest, PutsTheCommonOptionsFirst) {
  const std::vector<options::Option> specs =
      WithConnectionFlags({{"json", "", "as JSON"}});
  ASSERT_EQ(specs.size(), ConnectionFlagSpecs().size() + 1);
  EXPECT_EQ(specs.front().name, "server");
  EXPECT_EQ(specs.back().name, "json");
}

TEST(EndpointsTest, InterleavesAddressesAcrossChannels) {
  ConnectOptions o;
  o.server = "127.0.0.1:1,127.0.0.1:2,127.0.0.1:3";
  absl::StatusOr<std::unique_ptr<Endpoints>> e = Endpoints::Create(o, 2);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ((*e)->addresses(), 3);
  ASSERT_EQ((*e)->size(), 6);
  std::vector<std::string> order;
  for (int i = 0; i < (*e)->size(); ++i) order.push_back((*e)->address(i));
  EXPECT_THAT(order, ElementsAre("127.0.0.1:1", "127.0.0.1:2", "127.0.0.1:3",
                                 "127.0.0.1:1", "127.0.0.1:2", "127.0.0.1:3"));
  // Channels that never tried to connect are not failing: the next one.
  EXPECT_EQ((*e)->After(0), 1);
  EXPECT_EQ((*e)->After(5), 0);
  EXPECT_FALSE(Endpoints::Create(o, 0).ok());
  o.server = "";
  EXPECT_FALSE(Endpoints::Create(o).ok());
}

}  // namespace
}  // namespace gestyle::client
